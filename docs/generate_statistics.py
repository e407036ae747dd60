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
from collections.abc import Callable, Iterable, Sequence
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
    diverged = sum(r["status"] == "diverged" for r in group)
    failed = len(group) - len(ok) - diverged  # could not start, or a measurement failed
    if diverged:
        first += f" ({diverged} diverged)"
    if failed:
        first += f" ({failed} failed)"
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


# -- the verdict: the prose of "What the statistics support", every number from the tables ------
HANDLED = ("6.1 + filter", "6.1 beyond + filter", "6.3")  # limits with singular handling
FILTERED = ("6.1 + filter", "6.1 beyond + filter", "6.2", "6.3")  # a filter on the position


def _case(label: str) -> Case:
    return next(case for case in CASES if case.label == label)


def _runs(prefix: str, labels: Sequence[str], robots: Sequence[str] = ROBOTS) -> list[Row]:
    """Every row of the ``prefix`` studies of the cases ``labels`` on ``robots``."""
    return [r for label in labels for robot in robots
            for r in rows(f"{prefix}-{robot}-{_case(label).slug}")]  # fmt: skip


def _ok(table: Sequence[Row]) -> list[Row]:
    return [r for r in table if r["status"] == "ok"]


def _rings(table: Sequence[Row]) -> int:
    """Runs that ring (or did not finish)."""
    return sum(r["status"] != "ok" or r["measured/ringing_all"] > 0 for r in table)


def _crossed(table: Sequence[Row]) -> int:
    """Finished runs in which a joint left its window."""
    return sum(r["measured/limit_margin_all"] <= 0 for r in _ok(table))


def _status(table: Sequence[Row], status: str) -> int:
    return sum(r["status"] == status for r in table)


def _max(table: Sequence[Row], column: str, scale: float = 1.0) -> str:
    return _format(scale * float(values(table, column).max()))


def _min(table: Sequence[Row], column: str, scale: float = 1.0) -> str:
    return _format(scale * float(values(table, column).min()))


def _range(numbers: Sequence[float]) -> str:
    return f"{_format(min(numbers))}–{_format(max(numbers))}"


def _cells(robot: str) -> dict[tuple[float, float], list[Row]]:
    table = rows(f"field-{robot}")
    keys = sorted({(r["eta"], r["influence"]) for r in table})
    return {k: [r for r in table if (r["eta"], r["influence"]) == k] for k in keys}


def _worst(tables: Iterable[Sequence[Row]], column: str, scale: float = 1.0) -> list[float]:
    """The largest value of ``column`` in each table that has one."""
    found = [values(table, column) for table in tables]
    return [scale * float(v.max()) for v in found if v.size]


def verdict_figures() -> dict[str, str]:
    """The numbers of :data:`VERDICT`, computed from the studies' rows."""
    f: dict[str, str] = {}
    kept = _runs("claims", HANDLED) + _runs("faults", HANDLED)
    f["kept_runs"] = str(len(kept))
    f["kept_failed"] = str(len(kept) - sum(r["measured/limit_margin_all"] > 0 for r in _ok(kept)))
    f["closest_ideal"] = _min(_runs("claims", HANDLED), "measured/limit_margin_all")
    f["closest_faults"] = _min(_runs("faults", HANDLED), "measured/limit_margin_all")
    targets = [r for robot in ROBOTS for r in _ok(rows(f"field-idva+filter-{robot}"))]
    f["field_kept"] = str(sum(r["measured/limit_margin_all"] > 0 for r in targets))
    # (a) the field over its grid
    arm, panda = _cells("arm6"), _cells("panda")
    ringing = {k: _rings(v) for k, v in arm.items()}
    best = min(ringing, key=lambda k: (ringing[k], k))
    f["best_eta"], f["best_rho"] = f"{best[0]:g}", f"{best[1]:g}"
    f["best_rings"] = str(ringing[best])
    others = [n for k, n in ringing.items() if k != best]
    f["other_rings"] = f"{min(others)}–{max(others)}"
    f["best_speed"] = _max(arm[best], "measured/ringing_speed_all")
    f["panda_rings_min"] = str(min(_rings(v) for v in panda.values()))
    stiff = (max(k[0] for k in arm), min(k[1] for k in arm))
    f["stiff_eta"], f["stiff_rho"] = f"{stiff[0]:g}", f"{stiff[1]:g}"
    calm = [float(values(v, "measured/ringing_speed_all").max()) for k, v in panda.items() if k != stiff]
    f["panda_speed"] = _range(calm)
    f["panda_speed_stiff"] = _max(panda[stiff], "measured/ringing_speed_all")
    f["arm_orientation"] = _range(_worst(arm.values(), "measured/orientation_error_max"))
    f["panda_orientation"] = _range(_worst(panda.values(), "measured/orientation_error_max"))
    steps = [float(values(v, "max_torque_step").max()) for v in (*arm.values(), *panda.values())]
    f["field_steps"] = f"{_format(min(steps))}–{max(steps):.0f}"
    f["stiff_diverged_arm"] = str(_status(arm[stiff], "diverged"))
    f["stiff_diverged_panda"] = str(_status(panda[stiff], "diverged"))
    filtered_targets = rows("field-idva+filter-arm6") + rows("field-idva+filter-panda")
    f["targets_orientation"] = _max(filtered_targets, "measured/orientation_error_max", 1e3)
    f["targets_step"] = _max(filtered_targets, "max_torque_step")
    field_b = {robot: rows(f"claims-{robot}-{_case('6.1 field').slug}") for robot in ROBOTS}
    f["field_b_rings_arm"] = str(_rings(field_b["arm6"]))
    f["field_b_diverged_arm"] = str(_status(field_b["arm6"], "diverged"))
    f["field_b_rings_panda"] = str(_rings(field_b["panda"]))
    f["field_b_speed"] = _max(field_b["arm6"] + field_b["panda"], "measured/ringing_speed_all")
    # orientation, torque, rejoining, ideal runs with singular handling
    ideal = _runs("claims", FILTERED)
    f["ideal_orientation"] = _max(ideal, "measured/orientation_error_max", 1e3)
    f["field_b_orientation_arm"] = _max(field_b["arm6"], "measured/orientation_error_max")
    f["field_b_orientation_panda"] = _max(field_b["panda"], "measured/orientation_error_max")
    f["ideal_step"] = _max(ideal, "max_torque_step")
    f["ideal_runs"] = str(len(ideal))
    f["ideal_below_1"] = str(sum(r["max_torque_step"] < 1.0 for r in _ok(ideal)))
    slow_idva = [r for label in ("6.1 beyond + filter", "6.3") for robot in ROBOTS
                 for r in rows(f"slow-{robot}-{_case(label).slug}")]  # fmt: skip
    f["slow_step"] = _max(slow_idva, "max_torque_step")
    f["slow_step_63"] = _max([r for robot in ROBOTS for r in rows(f"slow-{robot}-6.3")], "max_torque_step")
    f["rejoin"] = _max(_runs("claims", ("6.1 + filter", "6.2", "6.3")), "measured/error_after", 1e3)
    singular = _runs("claims", ("6.2", "6.3"))
    f["singular_runs"] = str(len(singular))
    f["singular_diverged"] = str(len(singular) - len(_ok(singular)))
    f["singular_step"] = _max(singular, "max_torque_step")
    # the paper's 6.1 stack alone
    plain = {(label, robot): rows(f"claims-{robot}-{_case(label).slug}")
             for label in ("6.1", "6.1 beyond") for robot in ROBOTS}  # fmt: skip
    f["plain61_crossed"] = str(_crossed(plain["6.1", "arm6"]))
    f["plain61_diverged"] = str(_status(plain["6.1", "arm6"], "diverged"))
    beyond = plain["6.1 beyond", "arm6"]
    f["plain_beyond_failed"] = str(_crossed(beyond) + len(beyond) - len(_ok(beyond)))
    f["plain_beyond_panda_diverged"] = str(_status(plain["6.1 beyond", "panda"], "diverged"))
    f["plain_beyond_panda_crossed"] = str(_crossed(plain["6.1 beyond", "panda"]))
    f["plain_targets_diverged"] = str(_status(rows("field-idva-panda"), "diverged"))
    f["plain61_panda_kept"] = str(len(plain["6.1", "panda"]) - _crossed(plain["6.1", "panda"])
                                  - _status(plain["6.1", "panda"], "diverged"))  # fmt: skip
    with_filter = _runs("claims", ("6.1 + filter", "6.1 beyond + filter"))
    f["with_filter_runs"] = str(len(with_filter))
    f["with_filter_failed"] = str(_crossed(with_filter) + len(with_filter) - len(_ok(with_filter)))
    # IDVA's ringing
    panda_counts = [_rings(rows(f"claims-panda-{_case(label).slug}")) for label in HANDLED]
    f["panda_ring_range"] = f"{min(panda_counts)}–{max(panda_counts)}"
    f["panda_ring_speed"] = _max(_runs("claims", HANDLED, ("panda",)), "measured/ringing_speed_all")
    f["field_ring_speed_panda"] = _max(field_b["panda"], "measured/ringing_speed_all")
    f["arm_ring_max"] = str(max(_rings(rows(f"claims-arm6-{_case(label).slug}")) for label in HANDLED))
    pairs = [(label, robot) for label in SLOW_CASES for robot in ROBOTS]
    slow = {(label, robot): rows(f"slow-{robot}-{_case(label).slug}") for label, robot in pairs}
    short = {(label, robot): rows(f"claims-{robot}-{_case(label).slug}") for label, robot in pairs}
    f["slow_beyond_panda"] = str(_rings(slow["6.1 beyond + filter", "panda"]))
    f["short_beyond_panda"] = str(_rings(short["6.1 beyond + filter", "panda"]))
    f["slow_63_panda"] = str(_rings(slow["6.3", "panda"]))
    f["short_63_panda"] = str(_rings(short["6.3", "panda"]))
    f["slow_63_speed"] = _max(slow["6.3", "panda"], "measured/ringing_speed_all")
    f["slow_beyond_arm"] = str(_rings(slow["6.1 beyond + filter", "arm6"]))
    f["short_beyond_arm"] = str(_rings(short["6.1 beyond + filter", "arm6"]))
    f["slow_field_panda"] = str(_rings(slow["6.1 field", "panda"]))
    f["slow_field_speed"] = _max(slow["6.1 field", "panda"], "measured/ringing_speed_all")
    # the filter where it is not needed: the field's targets on arm6
    plain_t, filt_t = rows("field-idva-arm6"), rows("field-idva+filter-arm6")
    f["targets_plain_rings"], f["targets_filter_rings"] = str(_rings(plain_t)), str(_rings(filt_t))
    f["targets_plain_speed"] = _max(plain_t, "measured/ringing_speed_all")
    f["targets_filter_speed"] = _max(filt_t, "measured/ringing_speed_all")
    f["targets_plain_step"] = _max(plain_t, "max_torque_step")
    panda_t = rows("field-idva+filter-panda")
    f["targets_filter_rings_panda"] = str(_rings(panda_t))
    f["targets_filter_speed_panda"] = _max(panda_t, "measured/ringing_speed_all")
    f["targets_filter_step"] = _max(filt_t, "max_torque_step")
    # across u
    across = [r for r in _ok(ideal) if r.get("measured/error_across_singular_max") is not None]
    f["across_within"] = str(sum(r["measured/error_across_singular_max"] < 1e-3 for r in across))
    f["across_runs"] = str(len(ideal))
    f["across_max"] = _max(ideal, "measured/error_across_singular_max", 1e3)
    # faults
    faults_handled = _runs("faults", HANDLED)
    f["faults_crossed"] = str(_crossed(faults_handled) + len(faults_handled) - len(_ok(faults_handled)))
    model = {robot: rows(f"factor-model-error-{robot}-6.3") for robot in ROBOTS}
    f["model_orientation_arm"] = _max(model["arm6"], "measured/orientation_error_max", 1e3)
    f["model_orientation_panda"] = _max(model["panda"], "measured/orientation_error_max", 1e3)
    f["model_after"] = _range(_worst(model.values(), "measured/error_after", 1e3))
    for robot in ROBOTS:
        faulted = _runs("faults", FILTERED, (robot,))
        f[f"faults_orientation_{robot}"] = _max(faulted, "measured/orientation_error_max", 1e3)
    studies = [_runs("faults", (label,), (robot,)) for label in FILTERED for robot in ROBOTS]
    f["faults_after"] = _range(_worst(studies, "measured/error_after", 1e3))
    f["model_ring_63_panda"] = str(_rings(model["panda"]))
    f["ideal_ring_63_panda"] = str(_rings(rows("claims-panda-6.3")))
    noise = rows("factor-noise-arm6-6.3") + rows("factor-noise-panda-6.3")
    delay = rows("factor-delay-arm6-6.3") + rows("factor-delay-panda-6.3")
    f["noise_step"] = _max(noise, "max_torque_step")
    f["delay_step"] = _max(delay, "max_torque_step")
    f["delay_orientation"] = _max(delay, "measured/orientation_error_max", 1e3)
    for robot in ROBOTS:
        table = rows(f"faults-{robot}-{_case('6.1 field').slug}")
        f[f"faults_field_diverged_{robot}"] = str(_status(table, "diverged"))
    # the law (43)
    law = [r for short in SCENARIOS.values() for robot in ROBOTS
           for r in rows(f"schedule-{robot}-{short.replace(' ', '-')}") if r["feedforward"] == 0]  # fmt: skip
    f["law_short"] = _range([1e3 * r["measured/error_before"] for r in law if r["schedule"] == 0])
    f["law_slow"] = _range([1e3 * r["measured/error_before"] for r in law if r["schedule"] > 0])
    panda61 = {r["feedforward"]: r for r in rows("schedule-panda-6.1") if r["schedule"] == 0}
    f["law_panda_during"] = _format(1e3 * panda61[0.0]["measured/error_during"])
    f["ff_panda_during"] = _format(1e3 * panda61[1.0]["measured/error_during"])
    return f


#: The prose of "What the statistics support, and what they do not"; {names}: verdict_figures().
VERDICT = """\
**Supported.**

- *IDVA keeps the limits.* With singular handling (6.1 + filter, 6.1 beyond + filter, 6.3) a
  joint left its window in {kept_failed} of the {kept_runs} runs of (b) and (c), and in none for
  the {field_kept} of the field's 20 targets that IDVA with the filter ran: the closest any joint
  came was {closest_ideal} rad, {closest_faults} with model error, noise and delay.
- *The field can be tuned per configuration, not for all* (a), as far as priority and smoothness
  go; ringing alone separates them less. No cell of the η × ρ₀ grid is free of ringing for all
  targets: on arm6 the best (η = {best_eta}, ρ₀ = {best_rho}) rings for {best_rings} of 10 (at up
  to {best_speed} rad/s), the others for {other_rings}; on the Panda every cell rings for at least
  {panda_rings_min} of 10, at {panda_speed} rad/s ({panda_speed_stiff} in the stiffest, η =
  {stiff_eta}, ρ₀ = {stiff_rho}, which diverges for {stiff_diverged_arm} of the targets on arm6
  and {stiff_diverged_panda} on the Panda). IDVA as the paper has it rings for
  {targets_plain_rings} of the 10 on arm6 and diverges for {plain_targets_diverged} on the Panda
  (below); with the filter it rings for {targets_filter_rings} on arm6 (at up to
  {targets_filter_speed} rad/s) and {targets_filter_rings_panda} on the Panda (at up to
  {targets_filter_speed_panda} rad/s): slower than every cell on the Panda, not slower than the
  softest on arm6. What no setting gives for all targets is the rest: every cell turns the held
  tool by {arm_orientation} rad (arm6) and {panda_orientation} rad (the Panda) and steps the
  torque by {field_steps} N·m per tick; IDVA with the filter keeps the orientation within
  {targets_orientation} mrad and the torque steps within {targets_step} N·m. Over random starts
  (b) the field rings or diverges in {field_b_rings_arm} of 30 runs on arm6
  ({field_b_diverged_arm} diverge) and {field_b_rings_panda} of 30 on the Panda, at up to
  {field_b_speed} rad/s.
- *Priority keeps the orientation.* Within {ideal_orientation} mrad in every ideal IDVA run with a
  filter; the field, acting without priority, turns it by up to {field_b_orientation_arm} rad
  (arm6) and {field_b_orientation_panda} rad (the Panda) in (b).
- *No abrupt torque change.* In the {ideal_runs} ideal runs of (b) with a filter the largest step
  is {ideal_step} N·m per 2 ms tick, below 1 N·m in {ideal_below_1}; on the paper's 14 s schedule
  {slow_step} N·m at most ({slow_step_63} in 6.3).
- *The tool rejoins its path*, within {rejoin} mm in every ideal run with a filter where the path
  comes back and the constraints let go before the end.
- *The singular directions fade without harm*: {singular_diverged} of the {singular_runs} ideal
  runs of 6.2 and 6.3 diverge, the largest torque step is {singular_step} N·m.

**Not supported, or not as the paper has it.**

- *The 6.1 stack alone is not safe.* The paper's 6.1 stack (limits > orientation > position, no
  singular handling): in 6.1 on arm6 a joint left its window in {plain61_crossed} of 30 random
  runs and {plain61_diverged} diverged (on the Panda {plain61_panda_kept} of 30 kept their
  limits); in 6.1 beyond {plain_beyond_failed} of 30 failed on arm6, and on the Panda
  {plain_beyond_panda_diverged} diverged and {plain_beyond_panda_crossed} of the others left the
  window ({plain_targets_diverged} of the field's 10 targets diverged). Random starts and targets
  reach singular configurations the paper's one path avoids: on arm6 the elbow near straight
  (0.12 rad from straight in a run examined, from an earlier draw of these starts), on the
  Panda the one 6.3 shows (with the elbow held in its buffer and the orientation held the tool
  cannot change its distance from the shoulder: σ → 10⁻⁶ 1/kg, measured with the filter on);
  6.1 has nothing to fade them. With the filter of 6.2 and 6.3, {with_filter_failed} of the
  {with_filter_runs} such runs diverge or leave the window. The paper treats joint limits
  (6.1) and singularities (6.2) apart; over random starts they are needed together, as in its 6.3.
- *IDVA rings too, slowly, on our short schedule.* With a filter, a second turn within one stay
  in a buffer occurs in {panda_ring_range} of 30 ideal Panda runs per scenario (at up to
  {panda_ring_speed} rad/s, the field {field_ring_speed_panda}) and up to {arm_ring_max} of 30 on
  arm6: the under-damped transition of spec §3, not the over-damped one the paper argues. It is a
  matter of speed: on the paper's 14 s schedule {slow_beyond_panda} of 30 runs of 6.1 beyond +
  filter ring on the Panda ({short_beyond_panda} on the short one), {slow_63_panda} of 30 of 6.3
  ({short_63_panda}; at up to {slow_63_speed} rad/s), on arm6 {slow_beyond_arm} of 30 of 6.1
  beyond + filter ({short_beyond_arm}), while the field still rings in {slow_field_panda} of 30 on
  the Panda ({slow_field_speed} rad/s).
- *The filter costs some smoothness where it is not needed.* For the field's 10 targets on arm6,
  where IDVA without the filter does not diverge, it rings for {targets_plain_rings} of them
  without the filter and {targets_filter_rings} with it and steps the torque by up to
  {targets_plain_step} and {targets_filter_step} N·m. In a run examined (from an earlier draw of
  these targets) the logged σ of the position level — those of the IDVA branch with every limit
  block on — stay above the filter's thresholds; the fade acts in the branch with the wrist's
  limit off, whose smallest σ falls through 0.04 1/kg at 0.922 s while the limit is 0.76 on: the
  direction the limit takes is the one that turns singular, and the branch that has it fades it.
  The torques with and without the filter are equal to 10⁻¹² until that tick and differ by
  0.65 N·m 16 ms later.
- *Tracking across the faded direction* stays within 1 mm in {across_within} of the
  {across_runs} ideal runs with a filter, up to {across_max} mm in the others.
- *Model error, noise and delay* (c): with singular handling {faults_crossed} runs leave the
  window, but the accuracy goes. A simulated arm 20 % heavier than the model alone (on 6.3) turns
  the held orientation by up to {model_orientation_arm} mrad (arm6; {model_orientation_panda} on
  the Panda) and leaves the tool {model_after} mm off its path after the constraints let go — the
  gravity the PD laws do not compensate, an offset no task-transition method removes — and makes
  the Panda's 6.3 ring in {model_ring_63_panda} of 30 runs instead of {ideal_ring_63_panda}; with
  all three faults the orientation is off by up to {faults_orientation_arm6} mrad (arm6;
  {faults_orientation_panda} on the Panda), the path by {faults_after} mm. Noise of 10⁻⁴ rad and
  5·10⁻³ rad/s alone steps the torque by up to {noise_step} N·m per tick; one tick of delay alone
  costs little (≤ {delay_step} N·m, ≤ {delay_orientation} mrad). The field under the three faults
  diverges in {faults_field_diverged_arm6} of 30 runs on arm6 and {faults_field_diverged_panda}
  of 30 on the Panda.
- *The law (43)* trails the moving target by {law_short} mm on the short schedule and
  {law_slow} mm on the paper's 14 s one; the constraints act the same with either, except on the
  Panda in 6.1, where the trailing tool meets the limits differently ({law_panda_during} mm off
  its path while they act, against {ff_panda_during} mm with feed-forward)."""


def verdict() -> str:
    """:data:`VERDICT` with its numbers."""
    return VERDICT.format(**verdict_figures())


TABLES: dict[str, Callable[[], str]] = {
    "field": field_table,
    "claims": lambda: claims_table("claims"),
    "faults": lambda: claims_table("faults"),
    "factors": factors_table,
    "slow": slow_table,
    "verdict": verdict,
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


def _largest(column: str, scale: float = 1.0) -> Callable[[Sequence[Row]], float]:
    """The largest ``column`` × ``scale`` of a group's finished runs (NaN if none finished)."""

    def largest(group: Sequence[Row]) -> float:
        found = values(group, column)
        return scale * float(found.max()) if found.size else math.nan

    return largest


def _shown(value: float, fmt: str) -> str:
    """``value`` in ``fmt`` ("sig": three significant digits); "all diverged" for NaN (no run
    finished)."""
    if math.isnan(value):
        return "all diverged"
    return _format(value) if fmt == "sig" else fmt.format(value)


def field_figure(path: Path) -> Path:
    """Heat maps over η × ρ₀ per robot: the share of targets without ringing, the worst held-
    orientation error and the largest torque step; IDVA's values in each panel's title."""
    from taskstack.plots import _pyplot

    plt = _pyplot()
    panels: tuple[tuple[str, Callable[[Sequence[Row]], float], str], ...] = (
        ("targets without ringing", _share_without_ringing, "{:.0%}"),
        ("orientation, max [mrad]", _largest("measured/orientation_error_max", 1e3), "sig"),
        ("torque step, max [N·m]", _largest("max_torque_step"), "sig"),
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
                ax.text(b, a, _shown(value, fmt), ha="center", va="center", fontsize=7, color="w")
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
