"""The command line: list and run."""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pytest

from taskstack.cli import main


def test_list_shows_every_kind(capsys):
    assert main(["list"]) == 0
    out = capsys.readouterr().out
    for name in (
        "tasks:",
        "robots:",
        "dynamics:",
        "simulators:",
        "scenarios:",
        "plugins:",
        "pose",
        "joint_posture",
        "arm6",
        "pinocchio",
        "integrator",
        "ramped_lock",
        "taskstack_robots.plugin",
    ):
        assert name in out


def test_run_writes_log_metrics_and_plots(tmp_path, capsys):
    args = [
        "run",
        "ramped_lock",
        "--sim",
        "integrator",
        "--duration",
        "2.6",
        "--out",
        str(tmp_path),
    ]
    assert main(args) == 0
    folder = tmp_path / "ramped_lock-arm6-integrator"
    for file in ("log.npz", "log.csv", "metrics.json", "joints.png", "tasks.png", "torques.png"):
        assert (folder / file).stat().st_size > 1000, file
    metrics = json.loads((folder / "metrics.json").read_text())
    assert metrics["simulator"] == "integrator" and metrics["robot"] == "arm6"
    assert metrics["tasks"]["pose:tool0"]["final_error"] < 5e-3  # rejoining its path
    assert metrics["tasks"]["pose:tool0"]["max_error"] > 0.05  # the lock really interferes
    assert metrics["tasks"]["lock"]["max_error"] < 0.1  # fully on, it holds the joint
    assert metrics["max_torque_step"] < 1.0  # continuous through both ramps
    captured = capsys.readouterr()
    assert "max torque step" in captured.out and "100.0 %" in captured.err


def test_metrics_json_is_strict_json(tmp_path):
    """A task that never became active has no error figures: null, not NaN."""
    args = ["run", "ramped_lock", "--sim", "integrator", "--duration", "0.5", "--quiet"]
    assert main([*args, "--out", str(tmp_path)]) == 0
    text = (tmp_path / "ramped_lock-arm6-integrator" / "metrics.json").read_text()
    metrics = json.loads(text, parse_constant=lambda name: pytest.fail(f"non-JSON {name}"))
    assert metrics["tasks"]["lock"]["rms_error"] is None


def test_errors_exit_with_a_message(capsys):
    assert main(["run", "ramped_lock", "--sim", "gazebo", "--quiet"]) == 2
    assert "valid simulators" in capsys.readouterr().err
    assert main(["run", "dance", "--sim", "integrator"]) == 2
    assert "valid scenarios" in capsys.readouterr().err


def test_ctrl_c_exits_130_and_keeps_the_partial_log(tmp_path):
    """SIGINT to a real ``taskstack run`` (a long run on the integrator): exit status 130, a
    message with the time and tick, and the ticks that ran in a loadable log.npz."""
    import signal
    import subprocess
    import sys
    import threading
    import time

    from taskstack.log import RunLog

    command = [sys.executable, "-m", "taskstack.cli", "run", "ramped_lock", "--sim", "integrator",
               "--duration", "1e9", "--out", str(tmp_path)]  # fmt: skip
    def default_sigint() -> None:  # a shell's background job (CI) starts with SIGINT ignored
        signal.signal(signal.SIGINT, signal.SIG_DFL)

    process = subprocess.Popen(
        command, stderr=subprocess.PIPE, text=True, preexec_fn=default_sigint
    )
    folder = tmp_path / "ramped_lock-arm6-integrator"
    lines: list[str] = []
    reader = threading.Thread(target=lambda: lines.extend(iter(process.stderr.readline, "")))
    reader.start()  # the progress line says the loop runs (set-up may compile numba kernels)
    try:
        deadline = time.monotonic() + 120.0
        while not any("%" in line for line in lines):
            assert process.poll() is None and time.monotonic() < deadline, "".join(lines)
            time.sleep(0.05)
        time.sleep(0.5)  # some ticks
        process.send_signal(signal.SIGINT)
        process.wait(timeout=60)
    finally:
        process.kill()
        reader.join(timeout=10)
    err = "".join(lines)
    assert process.returncode == 130, err
    assert "taskstack: interrupted at t = " in err and "(tick " in err and "log.npz" in err
    log = RunLog.load(folder / "log.npz")
    assert len(log.time) > 10 and np.all(np.isfinite(log.tau))


def test_faults_and_torque_limits_from_the_command_line(capsys):
    argv = ["run", "pose_step", "--sim", "integrator", "--quiet", "--mass-scale", "1.2",
            "--q-noise", "1e-3", "--dq-noise", "1e-2", "--delay", "3", "--drop", "0.05",
            "--seed", "4", "--enforce-torque-limits", "--saturate"]  # fmt: skip
    assert main(argv) == 0
    out = capsys.readouterr().out
    assert "ticks over a limit" in out and "pose_step on robot arm6" in out
    assert main(["run", "pose_step", "--sim", "integrator", "--quiet", "--drop", "1.5"]) == 2
    assert "drop must be a probability in [0, 1), got 1.5" in capsys.readouterr().err


def test_run_takes_a_urdf_path_and_a_tool_frame(tmp_path, capsys):
    from taskstack_robots.example_robot_data import example_robot_data_dir

    urdf = example_robot_data_dir() / "ur_description" / "urdf" / "ur3_robot.urdf"
    args = ["run", "pose_step", "--robot", str(urdf), "--tool", "wrist_3_link", "--sim",
            "integrator", "--duration", "0.1", "--out", str(tmp_path), "--quiet"]  # fmt: skip
    assert main(args) == 0
    metrics = json.loads((tmp_path / "pose_step-ur3-integrator" / "metrics.json").read_text())
    assert metrics["robot"] == "ur3" and "pose:wrist_3_link" in metrics["tasks"]
    assert main(["run", "pose_step", "--robot", "no-such-arm", "--quiet"]) == 2
    assert "or give the path of a URDF or MJCF file" in capsys.readouterr().err


def test_check_and_run_fix_joints_and_repair_inertias(capsys):
    import pybullet_data

    data = Path(pybullet_data.getDataPath())
    panda = str(data / "franka_panda" / "panda.urdf")
    assert main(["check", panda, "--sim", "integrator", "--states", "1"]) == 2  # mimic: refused
    assert "mimics joint 'panda_finger_joint1'" in capsys.readouterr().err
    fingers = ["--fix", "panda_finger_joint1", "--fix", "panda_finger_joint2"]
    assert main(["check", panda, *fingers, "--sim", "integrator", "--states", "1"]) == 0
    xarm6 = str(data / "xarm" / "xarm6_robot.urdf")
    with pytest.warns(UserWarning, match="inertia tensors repaired"):
        assert main(["check", xarm6, "--repair-inertia", "--sim", "mujoco", "--states", "1"]) == 0


def test_version_and_help(capsys):
    with pytest.raises(SystemExit) as done:
        main(["--version"])
    assert done.value.code == 0
    out = capsys.readouterr().out
    assert out.startswith("taskstack 0.") and "pin " in out and "mujoco " in out
    with pytest.raises(SystemExit):
        main(["run", "--help"])
    text = capsys.readouterr().out
    for group in ("robot:", "controller:", "simulation:", "output:", "examples:"):
        assert group in text, group


def test_a_mistyped_name_gets_a_suggestion(capsys):
    assert main(["run", "ramped_lok", "--sim", "integrator", "--quiet"]) == 2
    assert "did you mean 'ramped_lock'?" in capsys.readouterr().err
    assert main(["run", "ramped_lock", "--sim", "mujocco", "--quiet"]) == 2
    assert "did you mean 'mujoco'?" in capsys.readouterr().err


def test_output_folders_name_what_changed_and_are_not_overwritten(tmp_path, capsys):
    args = ["run", "pose_step", "--sim", "integrator", "--duration", "0.05", "--quiet"]
    assert main([*args, "--out", str(tmp_path)]) == 0
    assert main([*args, "--out", str(tmp_path)]) == 0  # the first run's folder is kept
    assert "writing to" in capsys.readouterr().err
    first, second = tmp_path / "pose_step-arm6-integrator", tmp_path / "pose_step-arm6-integrator-2"
    assert (first / "log.npz").is_file() and (second / "log.npz").is_file()
    stamp = (first / "log.npz").stat().st_mtime_ns
    (first / "notes.txt").write_text("mine")
    assert main([*args, "--out", str(tmp_path), "--overwrite"]) == 0
    assert (first / "log.npz").stat().st_mtime_ns != stamp  # replaced
    assert (first / "notes.txt").read_text() == "mine"  # what taskstack did not write is kept
    assert (
        main([*args, "--out", str(tmp_path), "--enforce-torque-limits", "--mass-scale", "1.1"]) == 0
    )
    assert (tmp_path / "pose_step-arm6-integrator-enforced-faults" / "metrics.json").is_file()
    assert main([*args, "--out", str(tmp_path), "--name", "mine"]) == 0
    assert (tmp_path / "mine" / "metrics.json").is_file()
    for bad in ("..", ".", "../elsewhere", "a/b"):  # a name, not a path out of --out
        assert main([*args, "--out", str(tmp_path), "--name", bad, "--overwrite"]) == 2
        assert "--name must be a folder name" in capsys.readouterr().err
    before = sorted(p.name for p in first.iterdir())  # a failing run removes nothing
    assert main([*args[:3], "gazebo", *args[4:], "--out", str(tmp_path), "--overwrite"]) == 2
    assert sorted(p.name for p in first.iterdir()) == before


def test_no_simulator_banner_and_no_stray_files(tmp_path):
    """PyBullet's banner is not printed; MuJoCo writes no MUJOCO_LOG.TXT when a run diverges."""
    import subprocess
    import sys

    command = [sys.executable, "-m", "taskstack.cli", "run", "pose_step", "--sim", "pybullet",
               "--duration", "0.02", "--quiet"]  # fmt: skip
    done = subprocess.run(command, capture_output=True, text=True, cwd=tmp_path, timeout=120)
    assert done.returncode == 0, done.stderr
    assert "pybullet build time" not in done.stdout + done.stderr
    assert "argv[0]" not in done.stdout + done.stderr
    assert done.stdout.startswith("scenario pose_step on robot arm6, simulator pybullet")
    script = (
        "import numpy as np, warnings\n"
        "from taskstack.plugins import registry\nfrom taskstack.robots import load\n"
        "warnings.simplefilter('ignore')\n"
        "sim = registry().simulators.get_obj('mujoco')(load('arm6'))\n"
        "try:\n    sim.step(np.full(6, 1e12))\nexcept Exception as exc:\n    print(type(exc).__name__)\n"
    )
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True,
                          cwd=tmp_path, timeout=120)  # fmt: skip
    assert "DivergenceError" in done.stdout, done.stderr
    assert list(tmp_path.iterdir()) == []  # no MUJOCO_LOG.TXT


def test_the_collision_summary_prints_its_margin(capsys):
    """The collision run's summary says how close it came (above the 0.05 m safety distance)
    and which pair, and leaves pairs that never reached their buffers out of its table."""
    assert main(["run", "collision", "--sim", "integrator", "--quiet"]) == 0
    out = capsys.readouterr().out
    found = re.search(r"collision \(distances above a safety value\): (\d+) blocks, (\d+) active; "
                      r"closest ([0-9.]+) m \(tool~obstacle", out)  # fmt: skip
    assert found, out
    blocks, active, closest = int(found.group(1)), int(found.group(2)), float(found.group(3))
    assert 0.05 < closest < 0.15 and 0 < active < blocks
    assert "nan" not in out


def test_the_paper_figure_from_the_command_line(tmp_path, capsys):
    """--figures paper adds paper.png (and shows it in report.html) for a paper scenario;
    another scenario, or no --out, is refused before the run, naming the paper's scenarios."""
    args = ["run", "paper_6_1_joint_limit", "--sim", "integrator", "--quiet", "--duration", "1.0"]
    assert main([*args, "--out", str(tmp_path), "--figures", "paper"]) == 0
    folder = tmp_path / "paper_6_1_joint_limit-arm6-integrator"
    assert (folder / "paper.png").stat().st_size > 10_000
    assert 'src="paper.png"' in (folder / "report.html").read_text()
    assert main(["run", "pose_step", "--sim", "integrator", "--out", str(tmp_path),
                 "--figures", "paper"]) == 2  # fmt: skip
    assert "paper_6_1_joint_limit" in capsys.readouterr().err
    assert main([*args, "--figures", "paper"]) == 2
    assert "give --out DIR" in capsys.readouterr().err
