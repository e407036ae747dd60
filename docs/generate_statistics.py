"""The paper's claims as statistics: sweeps of the paper scenarios, their tables in docs/paper.md and
their figures under docs/figures/statistics/.

    .venv/bin/python docs/generate_statistics.py               # every sweep (1680 runs, 20 min)
    .venv/bin/python docs/generate_statistics.py --ray         # the same sweeps on a local Ray
    .venv/bin/python docs/generate_statistics.py --tables-only # from docs/figures/statistics/*.csv
    .venv/bin/python docs/generate_statistics.py --studies claims-arm6-6.1   # a subset

The studies (:data:`STUDIES`), each one :func:`taskstack.sweep.sweep` of one scenario on one robot
on MuJoCo:

- ``field-*``: the potential field over an η × ρ₀ grid, each cell over the same random targets
  beyond the joint's range (:data:`FIELD_TARGETS`: the far end moved by a random point within
  6 cm; seeds 0 … 9), and IDVA over those targets (same seeds, same targets), as the paper's
  stack and with the position level's SingularFilter (``+filter``);
- ``claims-*``: every paper scenario (and the field at the paper's η, ρ₀; and 6.1's stacks with
  the position level's SingularFilter, ``+filter``) over random starts (each joint moved by up to
  0.15 rad) and targets (the far end moved within 5 cm), 30 seeds;
- ``faults-*``: the same runs with a simulated arm 20 % heavier than the controller's model,
  noise on the measured q (10⁻⁴ rad) and q̇ (5·10⁻³ rad/s) and one tick of delay;
- ``factor-*``: 6.3 under each of those faults alone;
- ``slow-*``: some of the ``claims`` runs again on the paper's 14 s schedule;
- ``schedule-*``: each scenario with the short and the paper's 14 s schedule, with feed-forward
  and with the paper's law (43).

The sweeps run in ``--work`` (default ``sweeps/paper-statistics``; points done are skipped when run
again); each one's ``results.csv`` is copied to ``docs/figures/statistics/<study>.csv``, from which
the tables between the ``<!-- stats:NAME -->`` markers of docs/paper.md and the figures are built.
"""

from __future__ import annotations

import argparse
import math
import re
import shutil
import sys
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

import numpy as np

from taskstack.errors import DataError
from taskstack.sweep import load_rows, parse_axes, sweep

DOCS = Path(__file__).resolve().parent
FIGURES = DOCS / "figures" / "statistics"
PAPER_MD = DOCS / "paper.md"
ROBOTS = ("arm6", "panda")

#: Scenario → short name (the experiment).
SCENARIOS = {
    "paper_6_1_joint_limit": "6.1",
    "paper_6_1_beyond_range": "6.1 beyond",
    "paper_6_1_potential_field": "6.1 field",
    "paper_6_2_singularity": "6.2",
    "paper_6_3_limit_and_singularity": "6.3",
}
#: The scenarios whose path comes back (the tool can rejoin it after the constraints let go).
THERE_AND_BACK = (
    "paper_6_1_joint_limit", "paper_6_2_singularity", "paper_6_3_limit_and_singularity"
)  # fmt: skip
FIELD_GRID = ("eta=0.1,0.25,0.5,1,2", "influence=0.04,0.08,0.12,0.16")
#: The field's targets per robot: beyond the joint's range (on the Panda the setup's own target
#: already is, by 95 mm: further out it would be beyond the arm's reach too).
FIELD_TARGETS = {
    "arm6": ("target_scale=1.4", "target_spread=0.06"),
    "panda": ("target_scale=1", "target_spread=0.06"),
}
RANDOM = ("start_spread=0.15", "target_spread=0.05")
FAULTS = ("mass_scale=1.2", "q_noise=1e-4", "dq_noise=5e-3", "delay=1")
#: Each fault alone (on 6.3): the simulated arm 20 % heavier, the measured state noisy, one tick late.
FACTORS = {
    "model error": ("mass_scale=1.2",),
    "noise": ("q_noise=1e-4", "dq_noise=5e-3"),
    "delay": ("delay=1",),
}
LIMIT_AND_SINGULARITY = "paper_6_3_limit_and_singularity"
#: The paper's 14 s schedule, over the random starts and targets of some cases.
SLOW = ("schedule=14",)
SLOW_CASES = ("6.1 beyond + filter", "6.1 field", "6.3")
SCHEDULE = ("schedule=0,14", "feedforward=1,0")
FILTER = ("singular_filter=1",)


@dataclass(frozen=True)
class Case:
    """A row of the claims tables: ``scenario`` with ``axes`` added, labelled ``label``."""

    label: str
    scenario: str
    axes: tuple[str, ...] = ()

    @property
    def slug(self) -> str:
        return self.label.replace(" + ", "+").replace(" ", "-")


#: The claims tables' rows: the paper's stacks, and 6.1's with the position level's filter too.
CASES = (
    Case("6.1", "paper_6_1_joint_limit"),
    Case("6.1 + filter", "paper_6_1_joint_limit", FILTER),
    Case("6.1 beyond", "paper_6_1_beyond_range"),
    Case("6.1 beyond + filter", "paper_6_1_beyond_range", FILTER),
    Case("6.1 field", "paper_6_1_potential_field"),
    Case("6.2", "paper_6_2_singularity"),
    Case("6.3", "paper_6_3_limit_and_singularity"),
)


@dataclass(frozen=True)
class Study:
    """One sweep: ``scenario`` on ``robot`` over ``axes`` (``NAME=VALUES``) × ``seeds``."""

    name: str
    scenario: str
    robot: str
    axes: tuple[str, ...]
    seeds: int = 1

    @property
    def csv(self) -> Path:
        return FIGURES / f"{self.name}.csv"


def _studies() -> list[Study]:
    studies = []
    for robot in ROBOTS:
        targets = FIELD_TARGETS[robot]
        studies += [
            Study(f"field-{robot}", "paper_6_1_potential_field", robot, FIELD_GRID + targets, 10),
            Study(f"field-idva-{robot}", "paper_6_1_beyond_range", robot, targets, 10),
            Study(f"field-idva+filter-{robot}", "paper_6_1_beyond_range", robot, targets + FILTER, 10),
        ]
    for prefix, extra in (("claims", ()), ("faults", FAULTS)):
        for robot in ROBOTS:
            for case in CASES:
                name = f"{prefix}-{robot}-{case.slug}"
                studies.append(Study(name, case.scenario, robot, RANDOM + extra + case.axes, 30))
    for robot in ROBOTS:
        for factor, axes in FACTORS.items():
            name = f"factor-{factor.replace(' ', '-')}-{robot}-6.3"
            studies.append(Study(name, LIMIT_AND_SINGULARITY, robot, RANDOM + axes, 30))
    for robot in ROBOTS:
        for case in CASES:
            if case.label in SLOW_CASES:
                name = f"slow-{robot}-{case.slug}"
                studies.append(Study(name, case.scenario, robot, RANDOM + SLOW + case.axes, 30))
    for robot in ROBOTS:
        for scenario, short in SCENARIOS.items():
            name = f"schedule-{robot}-{short.replace(' ', '-')}"
            studies.append(Study(name, scenario, robot, SCHEDULE))
    return studies


STUDIES = {study.name: study for study in _studies()}


def run_study(
    study: Study, work: Path, executor: Literal["local", "ray"], jobs: int | None
) -> None:
    """Run (or resume) ``study``'s sweep under ``work`` and copy its table to docs."""
    result = sweep(
        study.scenario, parse_axes(study.axes), seeds=study.seeds, simulator="mujoco",
        robot=study.robot, out=work / study.name, executor=executor, jobs=jobs, plots=False,
    )  # fmt: skip
    FIGURES.mkdir(parents=True, exist_ok=True)
    shutil.copyfile(result.csv, study.csv)
    bad = [r for r in result.rows if r["status"] != "ok"]
    print(f"{study.name}: {len(result.rows)} points ({result.ran} run now, {len(bad)} not ok)")


# -- reading the tables ------------------------------------------------------------------------
Row = dict[str, Any]


def rows(study: str) -> list[Row]:
    """``study``'s rows from docs/figures/statistics/, numbers as floats, empty cells as None."""
    path = STUDIES[study].csv
    if not path.is_file():
        raise DataError(f"{path} is missing: run docs/generate_statistics.py --studies {study}")
    out = []
    for row in load_rows(path):
        parsed: Row = {}
        for key, text in row.items():
            try:
                parsed[key] = None if text == "" else float(text)
            except ValueError:
                parsed[key] = text
        out.append(parsed)
    return out


def values(table: Sequence[Row], column: str) -> np.ndarray:
    """``column`` of the ok rows that have it."""
    got = [r.get(column) for r in table if r["status"] == "ok"]
    return np.array([v for v in got if v is not None], dtype=float)


@dataclass(frozen=True)
class Claim:
    """A property a paper run should have: ``holds(row, scenario)`` → True, False, or None where
    it does not apply (say, a rejoining of the path in a run no constraint acted in)."""

    header: str
    holds: Callable[[Row, str], bool | None]
    worst: Callable[[Row, str], float | None]
    unit: str
    lowest_is_worst: bool = False


def _limited(scenario: str) -> bool:
    return scenario != "paper_6_2_singularity"


def _get(row: Row, column: str) -> float | None:
    return row.get(column)


#: The paper's properties (spec §9), one column each of the claims tables.
CLAIMS = (
    Claim(
        "limits kept",
        lambda r, s: r["measured/limit_margin_all"] > 0 if _limited(s) else None,
        lambda r, s: _get(r, "measured/limit_margin_all") if _limited(s) else None,
        "closest [rad]",
        lowest_is_worst=True,
    ),
    Claim(
        "no ringing in a buffer",
        lambda r, s: r["measured/ringing_all"] == 0 if _limited(s) else None,
        lambda r, s: _get(r, "measured/ringing_speed_all") if _limited(s) else None,
        "fastest [rad/s]",
    ),
    Claim(
        "orientation held (< 1 mrad)",
        lambda r, s: r["measured/orientation_error_max"] < 1e-3,
        lambda r, s: 1e3 * r["measured/orientation_error_max"],
        "max [mrad]",
    ),
    Claim(
        "torque step < 1 N·m",
        lambda r, s: r["max_torque_step"] < 1.0,
        lambda r, s: r["max_torque_step"],
        "max [N·m]",
    ),
    Claim(
        "rejoins its path (< 1 mm)",
        lambda r, s: None if _get(r, "measured/error_after") is None or s not in THERE_AND_BACK
        else r["measured/error_after"] < 1e-3,
        lambda r, s: None if _get(r, "measured/error_after") is None or s not in THERE_AND_BACK
        else 1e3 * r["measured/error_after"],
        "max [mm]",
    ),
    Claim(
        "tracks across u (< 1 mm)",
        lambda r, s: None if _get(r, "measured/error_across_singular_max") is None
        else r["measured/error_across_singular_max"] < 1e-3,
        lambda r, s: None if _get(r, "measured/error_across_singular_max") is None
        else 1e3 * r["measured/error_across_singular_max"],
        "max [mm]",
    ),
)


def _exercised(row: Row) -> bool:
    """Whether a constraint acted in the run (a limit block or the field active, a direction
    faded)."""
    return _get(row, "measured/constraint_start") is not None


def _maybe(row: Row, column: str, scale: float = 1.0) -> str:
    """``row[column]`` × ``scale``, formatted; "—" where the row has none."""
    value = row.get(column)
    return "—" if value is None else _format(scale * value)


def _format(value: float) -> str:
    if value == 0 or not math.isfinite(value):
        return f"{value:g}"
    digits = max(0, 2 - math.floor(math.log10(abs(value))))
    return f"{value:.{min(digits, 4)}f}"


def claims_table(prefix: str) -> str:
    """The claims table of the ``claims`` or ``faults`` studies, a row per case and robot."""
    entries = [
        (case.label, robot, f"{prefix}-{robot}-{case.slug}", case.scenario)
        for case in CASES
        for robot in ROBOTS
    ]
    return _claims_rows(entries)


def factors_table() -> str:
    """6.3 under each fault alone and all together, beside the ideal runs: a row per robot and
    condition."""
    entries = []
    for robot in ROBOTS:
        entries.append(("ideal", robot, f"claims-{robot}-6.3", LIMIT_AND_SINGULARITY))
        for factor in FACTORS:
            study = f"factor-{factor.replace(' ', '-')}-{robot}-6.3"
            entries.append((factor, robot, study, LIMIT_AND_SINGULARITY))
        entries.append(("all three", robot, f"faults-{robot}-6.3", LIMIT_AND_SINGULARITY))
    return _claims_rows(entries, first="condition")


def slow_table() -> str:
    """Some cases over the same random starts and targets on the short and the 14 s schedule."""
    entries = []
    for case in CASES:
        if case.label in SLOW_CASES:
            for robot in ROBOTS:
                entries.append((f"{case.label}, short", robot, f"claims-{robot}-{case.slug}", case.scenario))
                entries.append((f"{case.label}, 14 s", robot, f"slow-{robot}-{case.slug}", case.scenario))
    return _claims_rows(entries)


def _claims_rows(entries: Sequence[tuple[str, str, str, str]], first: str = "scenario") -> str:
    """Per (label, robot, study, scenario): the runs that finished, those a constraint acted in,
    then per claim "runs holding / runs it applies to (the worst value of a finished run)"; a
    diverged run fails every claim that applies."""
    header = [first, "robot", "runs ok", "constraint acted"]
    header += [f"{c.header}: runs, {c.unit}" for c in CLAIMS]
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    for label, robot, study, scenario in entries:
        table = rows(study)
        ok = [r for r in table if r["status"] == "ok"]
        cells = [label, robot, f"{len(ok)}/{len(table)}", str(sum(map(_exercised, ok)))]
        for claim in CLAIMS:
            verdicts = [(claim.holds(r, scenario), claim.worst(r, scenario)) for r in ok]
            applicable = [(v, w) for v, w in verdicts if v is not None]
            if not applicable:
                cells.append("—")
                continue
            holding = sum(bool(v) for v, _ in applicable)
            worst = [w for _, w in applicable if w is not None]
            extreme = min(worst) if claim.lowest_is_worst else max(worst)
            runs = len(applicable) + len(table) - len(ok)
            cells.append(f"{holding}/{runs} ({_format(extreme)})")
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def field_table() -> str:
    """Per robot and (η, ρ₀), over the field's targets: those without ringing (no second turn
    within a stay in a buffer, :func:`~taskstack.scenarios.paper.ringing`), the fastest ringing
    (:func:`~taskstack.scenarios.paper.ringing_speed`), the worst orientation error, the closest
    approach and the largest torque step; IDVA's last."""
    header = ["robot", "η [rad⁴/s²]", "ρ₀ [rad]", "targets without ringing", "fastest ringing [rad/s]",
              "orientation, max [mrad]", "closest to limit [rad]", "torque step, max [N·m]"]  # fmt: skip
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    for robot in ROBOTS:
        table = rows(f"field-{robot}")
        cells = sorted({(r["eta"], r["influence"]) for r in table})
        groups = [(f"{eta:g}", f"{rho:g}", [r for r in table
                   if r["eta"] == eta and r["influence"] == rho]) for eta, rho in cells]  # fmt: skip
        groups.append(("IDVA", "—", rows(f"field-idva-{robot}")))
        groups.append(("IDVA + filter", "—", rows(f"field-idva+filter-{robot}")))
        for eta, rho, group in groups:
            lines.append("| " + " | ".join([robot, eta, rho, *_field_cells(group)]) + " |")
    return "\n".join(lines)


def _field_cells(group: Sequence[Row]) -> list[str]:
    """Targets without ringing (of all: a diverged run counts against), then the worst values
    over the runs that finished ("diverged" if none did)."""
    ok = [r for r in group if r["status"] == "ok"]
    turns = values(ok, "measured/ringing_all")
    first = f"{int((turns == 0).sum())}/{len(group)}"
    if len(ok) < len(group):
        first += f" ({len(group) - len(ok)} diverged)"
    if not ok:
        return [first, "—", "—", "—", "—"]
    return [
        first,
        _format(values(ok, "measured/ringing_speed_all").max()),
        _format(1e3 * values(ok, "measured/orientation_error_max").max()),
        _format(values(ok, "measured/limit_margin_all").min()),
        _format(values(ok, "max_torque_step").max()),
    ]


def schedule_table() -> str:
    """Per scenario, robot, schedule and law: the tool's error before and while a constraint
    acts, the closest approach, extra turns in a buffer, orientation and torque step."""
    header = ["scenario", "robot", "schedule [s]", "law", "error before [mm]", "during [mm]",
              "closest to limit [rad]", "extra turns", "orientation [mrad]", "torque step [N·m]"]  # fmt: skip
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    for short in SCENARIOS.values():
        for robot in ROBOTS:
            for row in rows(f"schedule-{robot}-{short.replace(' ', '-')}"):
                schedule = "short" if row["schedule"] == 0 else f"{row['schedule']:g}"
                law = "feed-forward" if row["feedforward"] else "(43)"
                if row["status"] != "ok":
                    lines.append(f"| {short} | {robot} | {schedule} | {law} | {row['status']} |")
                    continue
                turns = row.get("measured/ringing_all")
                cells = [
                    short, robot, schedule, law,
                    _maybe(row, "measured/error_before", 1e3),
                    _maybe(row, "measured/error_during", 1e3),
                    _maybe(row, "measured/limit_margin_all"),
                    "—" if turns is None else f"{int(turns)}",
                    _maybe(row, "measured/orientation_error_max", 1e3),
                    _maybe(row, "max_torque_step"),
                ]  # fmt: skip
                lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


TABLES: dict[str, Callable[[], str]] = {
    "field": field_table,
    "claims": lambda: claims_table("claims"),
    "faults": lambda: claims_table("faults"),
    "factors": factors_table,
    "slow": slow_table,
    "schedule": schedule_table,
}


def _escaped(text: str) -> str:
    """``text`` as a literal in a regular expression's replacement."""
    return text.replace("\\", "\\\\")


def update_tables(path: Path = PAPER_MD) -> None:
    """Rewrite every ``<!-- stats:NAME -->`` … ``<!-- /stats:NAME -->`` block of ``path``."""
    text = path.read_text(encoding="utf-8")
    for name, build in TABLES.items():
        pattern = re.compile(
            rf"(<!-- stats:{name} -->\n).*?(<!-- /stats:{name} -->)", re.DOTALL
        )
        if not pattern.search(text):
            raise DataError(f"{path} has no <!-- stats:{name} --> … <!-- /stats:{name} --> block")
        text = pattern.sub(rf"\g<1>{_escaped(build())}\n\g<2>", text)
    path.write_text(text, encoding="utf-8")


# -- the figures -------------------------------------------------------------------------------


def _share_without_ringing(group: Sequence[Row]) -> float:
    """Of all the runs (a diverged one counts against)."""
    return float((values(group, "measured/ringing_all") == 0).sum() / len(group))


def _worst_orientation(group: Sequence[Row]) -> float:
    found = values(group, "measured/orientation_error_max")
    return 1e3 * float(found.max()) if found.size else math.nan


def _largest_torque_step(group: Sequence[Row]) -> float:
    found = values(group, "max_torque_step")
    return float(found.max()) if found.size else math.nan


def _shown(value: float, fmt: str) -> str:
    """``value`` in ``fmt``; "all diverged" for NaN (no run finished)."""
    return "all diverged" if math.isnan(value) else fmt.format(value)


def field_figure(path: Path) -> Path:
    """Heat maps over η × ρ₀ per robot: the share of targets without ringing, the worst held-
    orientation error and the largest torque step; IDVA's values in each panel's title."""
    from taskstack.plots import _pyplot

    plt = _pyplot()
    panels: tuple[tuple[str, Callable[[Sequence[Row]], float], str], ...] = (
        ("targets without ringing", _share_without_ringing, "{:.0%}"),
        ("orientation, max [mrad]", _worst_orientation, "{:.3g}"),
        ("torque step, max [N·m]", _largest_torque_step, "{:.2g}"),
    )
    fig, axes = plt.subplots(len(ROBOTS), len(panels), figsize=(12, 6.5), layout="constrained")
    for i, robot in enumerate(ROBOTS):
        table = rows(f"field-{robot}")
        idva = rows(f"field-idva-{robot}")
        filtered = rows(f"field-idva+filter-{robot}")
        etas = sorted({r["eta"] for r in table})
        rhos = sorted({r["influence"] for r in table})
        for j, (title, figure, fmt) in enumerate(panels):
            grid = np.array([[figure([r for r in table if r["eta"] == eta and r["influence"] == rho])
                              for rho in rhos] for eta in etas])  # fmt: skip
            ax = axes[i, j]
            image = ax.imshow(grid, origin="lower", aspect="auto", cmap="viridis")
            for (a, b), value in np.ndenumerate(grid):
                ax.text(b, a, fmt.format(value), ha="center", va="center", fontsize=7, color="w")
            ax.set_xticks(range(len(rhos)), [f"{v:g}" for v in rhos])
            ax.set_yticks(range(len(etas)), [f"{v:g}" for v in etas])
            ax.set_xlabel("ρ₀ [rad]", fontsize=8)
            ax.set_ylabel("η [rad⁴/s²]", fontsize=8)
            ax.set_title(
                f"{robot}: {title}\nIDVA: {_shown(figure(idva), fmt)}, "
                f"+ filter: {_shown(figure(filtered), fmt)}",
                fontsize=8,
            )
            fig.colorbar(image, ax=ax)
    fig.suptitle(
        "potential field over η × ρ₀, each cell over the same 10 random targets beyond the joint's range",
        fontsize=9,
    )
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return path


#: The claims figure's floor for the closest approach to a limit, rad (runs that ran away lie
#: far below it).
MARGIN_FLOOR = -0.05


def claims_figure(path: Path) -> Path:
    """Per scenario and robot, the distribution over the random runs, ideal (left) and with
    faults (right): closest approach to a limit, held-orientation error, largest torque step and
    the tool's error after the constraints let go (log scales where they span decades)."""
    from taskstack.plots import _pyplot

    plt = _pyplot()
    panels = (
        ("closest to a limit [rad]\n(▼: crossed by far)", "measured/limit_margin_all", 1.0, False),
        ("orientation error, max [mrad]", "measured/orientation_error_max", 1e3, True),
        ("torque step, max [N·m]", "max_torque_step", 1.0, True),
        ("error after [mm]", "measured/error_after", 1e3, True),
    )
    groups = [(case, robot) for case in CASES for robot in ROBOTS]
    fig, axes = plt.subplots(len(panels), 1, figsize=(12, 9), sharex=True, layout="constrained")
    rng = np.random.default_rng(0)  # the points' horizontal jitter
    for ax, (title, column, scale, log) in zip(axes, panels, strict=True):
        for k, (case, robot) in enumerate(groups):
            for offset, prefix, color in ((-0.18, "claims", "C0"), (0.18, "faults", "C3")):
                table = rows(f"{prefix}-{robot}-{case.slug}")
                if column == "measured/error_after" and case.scenario not in THERE_AND_BACK:
                    continue
                y = scale * values(table, column)
                if y.size == 0:
                    continue
                x = k + offset + rng.uniform(-0.06, 0.06, y.size)
                if not log:  # the runaway runs' far-off margins drawn at the panel's floor
                    low = y < MARGIN_FLOOR
                    ax.plot(x[low], np.full(low.sum(), MARGIN_FLOOR), "v", color=color,
                            markersize=5)  # fmt: skip
                    x, y = x[~low], y[~low]
                label = {"claims": "ideal", "faults": "model error, noise, delay"}[prefix]
                ax.plot(x, y, ".", color=color, alpha=0.6, markersize=4,
                        label=label if k == 0 else None)  # fmt: skip
        if log:
            ax.set_yscale("log")
        else:
            ax.axhline(0.0, color="k", linewidth=0.8)
            ax.set_ylim(MARGIN_FLOOR - 0.01, 0.16)
        ax.set_ylabel(title, fontsize=8)
        ax.tick_params(labelsize=7)
        ax.grid(axis="y", alpha=0.3)
    axes[0].legend(fontsize=7, loc="lower right")
    labels = [f"{case.label.replace(' + ', chr(10) + '+ ')}\n{robot}" for case, robot in groups]
    axes[-1].set_xticks(range(len(groups)), labels, fontsize=6)
    fig.suptitle("the paper's properties over 30 random starts and targets per scenario (MuJoCo)", fontsize=9)
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return path


def write_figures() -> list[Path]:
    """field.png and claims.png, stored with a 256-colour palette (a third of the size)."""
    from PIL import Image

    FIGURES.mkdir(parents=True, exist_ok=True)
    figures = [field_figure(FIGURES / "field.png"), claims_figure(FIGURES / "claims.png")]
    for png in figures:
        with Image.open(png) as image:
            image.convert("RGB").quantize(colors=256).save(png, optimize=True)
    return figures


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--studies", nargs="+", default=list(STUDIES), choices=list(STUDIES))
    parser.add_argument("--work", type=Path, default=Path("sweeps/paper-statistics"))
    parser.add_argument("--jobs", type=int, default=None, help="local workers (default: CPUs)")
    parser.add_argument("--ray", action="store_true", help="run the sweeps on a local Ray")
    parser.add_argument("--tables-only", action="store_true", help="only rebuild tables, figures")
    args = parser.parse_args(argv)
    if not args.tables_only:
        for name in args.studies:
            run_study(STUDIES[name], args.work, "ray" if args.ray else "local", args.jobs)
    if all(study.csv.is_file() for study in STUDIES.values()):
        update_tables()
        for figure in write_figures():
            print(f"wrote {figure.relative_to(DOCS.parent)}")
        print(f"updated the statistics tables of {PAPER_MD.relative_to(DOCS.parent)}")
    else:
        missing = [name for name, study in STUDIES.items() if not study.csv.is_file()]
        print(f"{len(missing)} studies not run yet; tables and figures wait for them: {missing}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
