"""Every example under examples/ runs and prints what it promises."""

from __future__ import annotations

import re
import runpy
import types
from pathlib import Path

import pytest

from taskstack.plugins import build_registry
from taskstack.testing import check_task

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


def _readme_python_blocks(section: str | None = None) -> list[str]:
    """The README's Python code blocks (of the section titled ``section`` only, if given)."""
    text = (Path(__file__).parent.parent / "README.md").read_text(encoding="utf-8")
    if section is not None:
        text = text.split(f"## {section}\n", 1)[1].split("\n## ", 1)[0]
    return re.findall(r"```python\n(.*?)```", text, flags=re.S)


def test_readme_snippets_run():
    """The README's usage snippets run as written (those of "Writing a task" below)."""
    plugin = _readme_python_blocks("Writing a task")
    blocks = [b for b in _readme_python_blocks() if b not in plugin]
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


def test_writing_a_task_snippets_run():
    task_code, hook_code, kit_code = _readme_python_blocks("Writing a task")
    namespace: dict[str, object] = {}
    exec(compile(task_code, "README.md", "exec"), namespace)
    report = check_task(namespace["FrameHeight"], "ur5")  # type: ignore[arg-type]
    assert report.blocks[0].startswith("height_") and report.jacobian_error < 1e-8
    exec(compile(hook_code, "README.md", "exec"), namespace)
    plugin = types.ModuleType("my_plugin")  # as an entry point would load it
    plugin.taskstack_register_tasks = namespace["taskstack_register_tasks"]  # type: ignore[attr-defined]
    registry = build_registry([plugin])
    assert registry.tasks.get_obj("my_frame_height") is namespace["FrameHeight"]
    compile(kit_code, "README.md", "exec")  # the kit's test: runs in a plugin's own suite
    assert "check_task(task" in kit_code
