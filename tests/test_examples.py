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
    if path.name in CHECKS:
        CHECKS[path.name](out)


def _number(pattern: str, out: str, group: int = 1) -> float:
    found = re.search(pattern, out)
    assert found, f"{pattern!r} not in\n{out}"
    return float(found.group(group))


def _joint_limits(out: str) -> None:
    """The elbow, sent 0.3 rad past its upper limit (2.5 rad), stops inside its buffer
    [2.35, 2.5] rad; without the limit task it reaches the target."""
    most = _number(r"elbow at most ([0-9.]+) rad", out)
    assert 2.35 < most < 2.5  # measured 2.4527
    margin = _number(r"margin to the limit ([0-9.-]+) rad", out)
    assert 0.02 < margin < 0.15  # measured 0.0473
    assert 0.5 < _number(r"peak h ([0-9.]+)", out) < 1.0  # measured 0.774: never at the limit
    assert 1.0 < _number(r"([0-9.]+) s in the buffer", out) < 2.3  # measured 1.37
    assert _number(r"largest torque step ([0-9.]+) N·m", out) < 1.0  # measured 0.557
    assert abs(_number(r"without: elbow at ([0-9.]+) rad", out) - 2.8) < 1e-3
    assert _number(r"without: .* margin ([0-9.-]+) rad", out) < -0.29


def _singularity(out: str) -> None:
    """Driven 4 cm past its reach, the filtered arm rests short of the target with the weakest
    direction faded and the torque within the effort limits; with velocity limits, the joints
    below theirs; the torque steps halve with the period; unfiltered, the run diverges."""
    torque = [float(x) for x in re.findall(r"max \|tau\|/effort ([0-9.]+)", out)]
    speed = [float(x) for x in re.findall(r"max \|dq\|/velocity limit ([0-9.]+)", out)]
    h = [float(x) for x in re.findall(r"weakest direction: h ([0-9.]+)", out)]
    short = [float(x) for x in re.findall(r"the tool rests ([0-9.]+) cm short", out)]
    rest = [float(x) for x in re.findall(r"short, \|dq\| ([0-9.e+-]+) rad/s", out)]
    assert len(torque) == len(speed) == len(h) == len(short) == len(rest) == 2
    assert max(torque) < 1.0  # measured 0.96, 0.63
    assert speed[0] > 1.5 and speed[1] < 1.0  # measured 2.00 without velocity limits, 0.96 with
    assert all(0.05 < x < 0.5 for x in h)  # measured 0.18: faded, not dropped
    assert all(10.0 < x < 25.0 for x in short) and max(rest) < 1e-6  # 16.4 cm, at rest
    ratio = _number(r"ratio to 2 ms ([0-9.]+)", out)
    assert 0.4 < ratio < 0.6  # measured 0.50: continuous (a jump would not shrink)
    assert 0.5 < _number(r"without the filter: diverged at t = ([0-9.]+) s", out) < 2.0


def _collision_obstacle(out: str) -> None:
    """The tool sphere stays above the safety distance from the ball and rejoins its path; the
    same path without avoidance runs 3 cm into the ball."""
    closest = _number(r"with avoidance: closest ([0-9.-]+) m", out)
    assert 0.05 < closest < 0.15  # measured 0.0864 (safety 0.05 m, buffer edge 0.15 m)
    assert 0.3 < _number(r"peak h ([0-9.]+)", out) < 1.0  # measured 0.707
    assert _number(r"final error ([0-9.e+-]+) m", out) < 1e-6  # measured 1.1e-10
    assert _number(r"largest torque step ([0-9.]+) N·m", out) < 1.0  # measured 0.456
    assert _number(r"without: closest ([0-9.-]+) m", out) < -0.025  # measured -0.0300


def _swap_simulators(out: str) -> None:
    """The three simulators run the same trajectory to round-off; their own joint limits differ:
    none (integrator), soft (MuJoCo, a small overshoot), hard (PyBullet)."""
    rows = re.findall(
        r"(\w+)\s+final pose error ([0-9.e+-]+), largest torque step ([0-9.]+) N·m, "
        r"vs integrator: q ([0-9.e+-]+) rad, tau ([0-9.e+-]+) N·m",
        out,
    )
    assert [r[0] for r in rows] == ["integrator", "mujoco", "pybullet"]
    for _, final, step, q_gap, tau_gap in rows:
        assert float(final) < 1e-6 and float(step) < 1.0
        assert float(q_gap) < 1e-10 and float(tau_gap) < 1e-8  # measured 3e-15 rad, 2e-12 N·m
    elbow = dict(re.findall(r"(\w+)\s+elbow at most ([0-9.]+) rad", out))
    assert abs(float(elbow["integrator"]) - 2.8) < 1e-3  # no limits
    assert 2.5 < float(elbow["mujoco"]) < 2.53  # soft: measured 2.5121
    assert 2.5 <= float(elbow["pybullet"]) < 2.505  # hard: measured 2.5010
    assert out.count(": pass\n") == 3
    assert "every simulator simulates the controller's model: True" in out


def _torque_limits(out: str) -> None:
    """Reported, the torque goes to twice the limits; clipped at the actuators, the top level
    (orientation) is thrown off by tens of mrad; enforced, the torque stays within the limits and
    the orientation within a few mrad."""
    ratio = [float(x) for x in re.findall(r"commanded max \|tau\|/limit ([0-9.]+)", out)]
    orientation = [float(x) for x in re.findall(r"orientation error at most ([0-9.]+) mrad", out)]
    settled = [float(x) for x in re.findall(r"within 1 mm from t = ([0-9.]+) s", out)]
    assert len(ratio) == len(orientation) == len(settled) == 3
    assert ratio[0] > 1.5 and ratio[1] > 1.5  # measured 1.984: the stack asks for more
    assert ratio[2] <= 1.0 + 1e-9  # enforced
    assert orientation[0] < 0.1 and orientation[1] > 20.0  # measured 0.02, 37.8 mrad
    assert orientation[2] < 0.2 * orientation[1]  # measured 1.80: the priorities kept
    assert all(0.2 < t < 0.5 for t in settled)  # measured 0.292, 0.286, 0.306 s


def _reading_a_run(out: str) -> None:
    """The files of a run, read back: the same arrays, the same metrics, every figure."""
    for name in ("log.npz", "log.csv", "metrics.json", "joints.png", "torques.png", "report.html"):
        assert name in out.splitlines()[0], name
    assert "log.npz loads back the run: True" in out
    assert "1750 ticks of 2 ms, 6 joints" in out
    assert "summarize(loaded log) gives the same: True" in out
    assert "report.html shows them all: True" in out
    assert _number(r"max torque step ([0-9.]+) N·m", out) < 1.0  # measured 0.1555
    assert abs(_number(r"lock active ([0-9.]+) s", out) - 1.4) < 0.01  # 2 ramps of 0.4 s + 0.6 s


CHECKS = {
    "joint_limits.py": _joint_limits,
    "singularity.py": _singularity,
    "collision_obstacle.py": _collision_obstacle,
    "swap_simulators.py": _swap_simulators,
    "torque_limits.py": _torque_limits,
    "reading_a_run.py": _reading_a_run,
}


def test_every_example_has_its_checks():
    """A new example gets assertions on what it prints (those before CHECKS are inline)."""
    inline = {"pose_arm6.py", "self_collision_panda.py", "robot_plugin.py"}
    assert {p.name for p in EXAMPLES} == inline | set(CHECKS)


@pytest.mark.parametrize("path", EXAMPLES, ids=lambda p: p.name)
def test_example_says_what_it_shows_and_how_to_run_it(path):
    """Each example: a module docstring with "Run: ``python examples/<name>``", a main(), and
    ``if __name__ == "__main__": main()``."""
    text = path.read_text(encoding="utf-8")
    assert text.startswith('"""') and f"python examples/{path.name}" in text
    assert "\ndef main() -> None:" in text
    assert text.rstrip().endswith('if __name__ == "__main__":\n    main()')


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
