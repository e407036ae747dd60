"""The tick benchmark runs end to end in its quick mode and writes its docs page (no timing checks)."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

SCRIPT = Path(__file__).resolve().parents[1] / "benchmarks" / "tick.py"
SECTIONS = (
    "1. Basic stacks",
    "2a. Levels",
    "2b. Each extra level",
    "3. m blocks in transition",
    "4. Collision scenario",
    "5. Baselines",
    "5b. Ratios",
    "6. Closed loop",
    "Targets",
)


def _load_script():
    spec = importlib.util.spec_from_file_location("taskstack_bench_tick", SCRIPT)
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # dataclasses look their module up while the class is built
    try:
        spec.loader.exec_module(module)
    finally:
        del sys.modules[spec.name]
    return module


def test_short_run_prints_every_section_and_writes_the_docs(tmp_path, capsys):
    tick = _load_script()
    docs = tmp_path / "performance.md"
    assert tick.main(["--short", "--write-docs", str(docs)]) == 0
    out = capsys.readouterr().out
    for header in SECTIONS:
        assert f"\n{header}" in out, header
    text = docs.read_text(encoding="utf-8")
    assert "## Machine" in text and "pinocchio:" in text and "CPU:" in text
    assert "## Targets" in text
    assert "| case | target | measured | status |" in text
    for row in (
        "joint limits > orientation > position > posture, none in transition (Panda)",
        "the same with m = 3 in transition (exact)",
        "m = 6 (exact)",
        "m = 10 (exact)",
        "each extra level",
        "closed loop, ramped_lock on MuJoCo, 500 Hz",
    ):
        assert f"| {row}" in text, row
    assert "## Why" in text and "(no analysis" not in text  # benchmarks/why.md, included
    for header in SECTIONS[:-1]:
        assert f"### {header}" in text, header


def test_soak_script_runs_short(capsys):
    """The soak benchmark's loop (insertions and removals included) in a few hundred ticks."""
    path = SCRIPT.with_name("soak.py")
    spec = importlib.util.spec_from_file_location("taskstack_bench_soak", path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module
    try:
        spec.loader.exec_module(module)
        assert module.main(["--ticks", "1200", "--window", "200"]) == 0
    finally:
        del sys.modules[spec.name]
    out = capsys.readouterr().out
    assert "soak: 1200 ticks" in out and "end / start: median" in out


def test_the_collision_benchmark_runs():
    """benchmarks/collision.py end to end on a few states (figures printed, none checked)."""
    import subprocess

    script = SCRIPT.parent / "collision.py"
    done = subprocess.run(
        [sys.executable, str(script), "--ticks", "5"], capture_output=True, text=True, check=True
    )
    assert "pairs with derivatives per tick" in done.stdout
    assert "task / every pair with derivatives" in done.stdout


def test_the_sweep_benchmark_runs_and_finds_the_tables_identical(capsys):
    """benchmarks/sweep.py on 8 points: in process, on the process pool and on Ray."""
    import runpy

    module = runpy.run_path(str(SCRIPT.parent / "sweep.py"))
    assert module["main"](["--points", "8"]) == 0
    assert "tables identical on every executor: True" in capsys.readouterr().out
