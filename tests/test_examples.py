"""Every example under examples/ runs and prints what it promises."""

from __future__ import annotations

import re
import runpy
from pathlib import Path

import pytest

EXAMPLES = sorted((Path(__file__).parent.parent / "examples").glob("*.py"))


def test_examples_exist():
    assert EXAMPLES


@pytest.mark.parametrize("path", EXAMPLES, ids=lambda p: p.name)
def test_example_runs(path, capsys):
    runpy.run_path(str(path), run_name="__main__")
    out = capsys.readouterr().out
    if path.name == "pose_arm6.py":
        final = float(re.search(r"final ([0-9.e+-]+) m", out).group(1))
        step = float(re.search(r"torque step between ticks: ([0-9.]+)", out).group(1))
        assert final < 1e-4 and step < 1.0
    if path.name == "self_collision_panda.py":  # every pair held above d_s = 0.03 m
        found = re.search(r"smallest self distance ([0-9.]+) m, to the table ([0-9.]+) m", out)
        assert float(found.group(1)) > 0.03 and float(found.group(2)) > 0.03
        assert "17 bodies, 44 self pairs from SRDF" in out
    if path.name == "robot_plugin.py":
        assert "\npassed\n" in out  # every simulator simulates the UR10 as the controller models it
        assert float(re.search(r"final error ([0-9.e+-]+)", out).group(1)) < 1e-6


def _readme_python_blocks() -> list[str]:
    text = (Path(__file__).parent.parent / "README.md").read_text(encoding="utf-8")
    return re.findall(r"```python\n(.*?)```", text, flags=re.S)


def test_readme_snippets_run():
    """The README's usage snippets run as written (the plugin snippet needs a package around it)."""
    blocks = [b for b in _readme_python_blocks() if "hookimpl" not in b]
    assert len(blocks) == 4
    swap, usage, engine, constraints = blocks
    namespace: dict = {}
    exec(swap, namespace)
    assert namespace["result"].simulator == "integrator"
    assert namespace["result"].metrics.tasks[f"pose:{namespace['tool']}"].final_error < 1e-3
    exec(usage, namespace)
    assert namespace["log"].max_torque_step() < 1.0
    exec(engine, namespace)
    result = namespace["result"]
    assert result.tau.shape == (7,) and result.levels[1].rank == 6 and result.subsets_evaluated == 4
    exec(constraints, namespace)
    directions = namespace["record"].engine.levels[2].directions
    assert len(directions) == 3 and all(0.0 <= h <= 1.0 for _, h in directions)
