"""Draw the figures of docs/concepts.md from taskstack's own activation functions and a short run.

    .venv/bin/python docs/generate_concepts.py                 # into docs/figures/concepts/
    .venv/bin/python docs/generate_concepts.py --out /tmp/fig  # somewhere else

Writes four PNGs (a few seconds; the run is on the embedded integrator):

* ``joint_limit_activation.png``: spec §4, (24)–(26), with the paper's numbers (limits ±0.78 rad,
  buffer β = 0.15 rad: h(±0.63) = 0, h(±0.705) = 0.5, h(±0.78) = 1; the paper's Fig. 2), and its
  slope, at most π/(2β);
* ``singular_activation.png``: h(σ) of a SingularFilter with σ_lo = 0.01, σ_hi = 0.02 (the
  paper's Fig. 3), and the gain h(σ)/σ the filtered level applies against the plain inverse 1/σ;
* ``distance_activation.png``: h(d) of a collision pair (safety distance 0.05 m, buffer 0.10 m,
  CollisionAvoidance's defaults);
* ``transition.png``: arm6 follows a tool path while a lock of its first joint is inserted above
  it and removed again, once with 0.3 s ramps (IDVA) and once switched at once: the lock's h, the
  joint torques, and the largest torque change between ticks.

PNGs are stored with a 256-colour palette (as docs/generate_paper.py does) when Pillow is there.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from taskstack import Controller, JointPosture, Level, Pose, Stack
from taskstack.activation import SingularFilter, distance_activation, joint_limit_activation
from taskstack.log import RunLog
from taskstack.plugins import registry
from taskstack.references import MinimumJerk
from taskstack.robots import load
from taskstack.runner import run

FIGURES = Path(__file__).resolve().parent / "figures" / "concepts"
#: The files this script writes.
NAMES = (
    "joint_limit_activation.png",
    "singular_activation.png",
    "distance_activation.png",
    "transition.png",
)
#: The paper's joint limits and buffer (§6.1), rad.
LIMIT, BUFFER = 0.78, 0.15
#: The paper's singular thresholds (Fig. 3).
SIGMA_LOW, SIGMA_HIGH = 0.01, 0.02
#: CollisionAvoidance's defaults, m.
SAFETY, DISTANCE_BUFFER = 0.05, 0.10
#: The lock's timeline in the transition run, s.
LOCK_IN, LOCK_OUT, RAMP = 0.5, 1.5, 0.3


def _pyplot():  # noqa: ANN202 - matplotlib's module
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def joint_limit_figure(path: Path) -> Path:
    """h(q) and dh/dq for limits ±LIMIT with buffer BUFFER."""
    plt = _pyplot()
    q = np.linspace(-0.9, 0.9, 3601)
    h = np.array([joint_limit_activation(x, -LIMIT, LIMIT, BUFFER) for x in q])
    fig, (top, bottom) = plt.subplots(2, 1, figsize=(7.0, 4.2), sharex=True, layout="constrained")
    for ax in (top, bottom):
        for side in (-1, 1):
            ax.axvspan(side * (LIMIT - BUFFER), side * LIMIT, color="C1", alpha=0.12, linewidth=0)
            ax.axvline(side * LIMIT, color="k", linestyle="--", linewidth=0.8)
    top.plot(q, h, color="C0")
    marks = [-0.78, -0.705, -0.63, 0.63, 0.705, 0.78]
    top.plot(marks, [joint_limit_activation(x, -LIMIT, LIMIT, BUFFER) for x in marks], "o",
             color="C3", markersize=4)  # fmt: skip
    for x in (0.63, 0.705, 0.78):
        value = joint_limit_activation(x, -LIMIT, LIMIT, BUFFER)
        top.annotate(f"h({x:g}) = {value:g}", (x, value), (x - 0.33, value * 0.8 + 0.08),
                     fontsize=7, arrowprops={"arrowstyle": "-", "linewidth": 0.5})  # fmt: skip
    top.set_ylabel("h")
    top.set_ylim(-0.05, 1.1)
    top.set_title(
        f"joint-limit activation (spec §4): limits ±{LIMIT} rad, buffer β = {BUFFER} rad "
        "(shaded), inside the range",
        fontsize=9,
    )
    slope = np.gradient(h, q)
    bottom.plot(q, slope, color="C2")
    bottom.axhline(np.pi / (2 * BUFFER), color="k", linestyle=":", linewidth=0.8)
    bottom.axhline(-np.pi / (2 * BUFFER), color="k", linestyle=":", linewidth=0.8)
    bottom.set_ylabel("dh/dq [1/rad]")
    bottom.set_xlabel("joint angle q [rad]  (dotted: ±π/(2β), the largest slope; C¹ everywhere)")
    return _save(fig, plt, path)


def singular_figure(path: Path) -> Path:
    """h(σ) of SingularFilter(SIGMA_HIGH, SIGMA_LOW), and the filtered gain h(σ)/σ."""
    plt = _pyplot()
    singular = SingularFilter(sigma_high=SIGMA_HIGH, sigma_low=SIGMA_LOW)
    sigma = np.linspace(1e-4, 0.03, 3000)
    h = singular.activation(sigma)
    fig, (top, bottom) = plt.subplots(2, 1, figsize=(7.0, 4.2), sharex=True, layout="constrained")
    top.plot(sigma, h, color="C0")
    top.axvspan(SIGMA_LOW, SIGMA_HIGH, color="C1", alpha=0.12, linewidth=0)
    top.set_ylabel("h(σ)")
    top.set_ylim(-0.05, 1.1)
    top.set_title(
        f"singular-direction activation (spec §4, §6): σ_lo = {SIGMA_LOW}, σ_hi = {SIGMA_HIGH}",
        fontsize=9,
    )
    bottom.semilogy(sigma, 1.0 / sigma, color="C3", linestyle="--", label="1/σ (plain inverse)")
    gain = np.where(h > 0.0, h / sigma, np.nan)
    bottom.semilogy(sigma, gain, color="C0", label="h(σ)/σ (filtered)")
    bottom.axhline(1.0 / SIGMA_LOW, color="k", linestyle=":", linewidth=0.8, label="1/σ_lo")
    bottom.axvspan(SIGMA_LOW, SIGMA_HIGH, color="C1", alpha=0.12, linewidth=0)
    bottom.set_ylim(10.0, 2e4)
    bottom.set_ylabel("gain of the direction")
    bottom.set_xlabel("σ, eigenvalue of the level's M A⁻¹ Mᵀ (1/kg for a position level)")
    bottom.legend(fontsize=7, loc="upper right")
    return _save(fig, plt, path)


def distance_figure(path: Path) -> Path:
    """h(d) for a collision pair with CollisionAvoidance's default safety distance and buffer."""
    plt = _pyplot()
    d = np.linspace(0.0, 0.2, 2001)
    h = np.array([distance_activation(x, SAFETY, DISTANCE_BUFFER) for x in d])
    fig, ax = plt.subplots(figsize=(7.0, 2.4), layout="constrained")
    ax.plot(d, h, color="C0")
    ax.axvspan(SAFETY, SAFETY + DISTANCE_BUFFER, color="C1", alpha=0.12, linewidth=0)
    ax.axvline(SAFETY, color="k", linestyle="--", linewidth=0.8)
    ax.set_ylim(-0.05, 1.1)
    ax.set_ylabel("h(d)")
    ax.set_xlabel(
        f"distance d [m]  (dashed: safety distance d_s = {SAFETY} m; shaded: buffer "
        f"β_d = {DISTANCE_BUFFER} m)"
    )
    ax.set_title(
        "collision-pair activation (spec §7): the joint-limit shape, free side", fontsize=9
    )
    return _save(fig, plt, path)


def transition_run(ramp: float) -> tuple[RunLog, tuple[str, ...]]:
    """arm6's tool moves 0.15 m along y while a lock of its first joint, inserted above the path,
    ramps in at LOCK_IN and out at LOCK_OUT over ``ramp`` s (0: switched at once)."""
    robot = load("arm6")
    pose = Pose(robot.tool_frame)
    stack = Stack([Level([], name="lock"), Level([pose], name="main"), Level([JointPosture()])])
    controller = Controller(robot, stack)
    start = controller.frame(robot.tool_frame, robot.home_q).position_in_world
    goal = start + np.array([0.0, 0.15, 0.0])
    pose.set_target(position=MinimumJerk(start, goal, duration=2.0, start_time=0.2))
    lock = JointPosture(joints=[controller.model.joint_names[0]], name="lock")
    stack.insert(lock, "lock", over=ramp, at=LOCK_IN)
    stack.remove("lock", over=ramp, at=LOCK_OUT)
    simulator = registry().simulators.get_obj("integrator")(robot)
    log = run(controller, simulator, duration=2.5)
    return log, controller.model.joint_names


def transition_figure(path: Path) -> Path:
    """The lock's h, the joint torques and the torque steps, ramped against switched."""
    plt = _pyplot()
    ramped, joints = transition_run(RAMP)
    switched, _ = transition_run(0.0)
    fig, axes = plt.subplots(4, 1, figsize=(7.5, 7.0), sharex=True, layout="constrained")
    for log, style, label in ((ramped, "-", f"ramped over {RAMP} s"), (switched, "--", "switched")):
        axes[0].plot(log.time, np.nan_to_num(log.activation["lock"]), style, label=label)
    axes[0].set_ylabel("h of the lock")
    axes[0].set_ylim(-0.05, 1.1)
    axes[0].legend(fontsize=7, loc="upper right")
    for ax, log, what in ((axes[1], ramped, "ramped"), (axes[2], switched, "switched")):
        for j in (0, 1, 2):
            ax.plot(log.time, log.tau[:, j], color=f"C{j}", label=joints[j])
        ax.set_ylabel(f"τ [N·m]\n{what}")
        ax.legend(fontsize=7, loc="upper right", ncol=3)
    for log, style, label in ((ramped, "-", "ramped"), (switched, "--", "switched")):
        axes[3].semilogy(log.time[1:], np.maximum(log.torque_steps(), 1e-6), style, label=label)
    axes[3].set_ylabel("max |Δτ| per tick\n[N·m]")
    axes[3].legend(fontsize=7, loc="upper right")
    axes[3].set_xlabel(
        f"time [s]  (lock inserted at {LOCK_IN} s, removed at {LOCK_OUT} s; 2 ms ticks)"
    )
    fig.suptitle("a task inserted and removed: activation and joint torque", fontsize=9)
    return _save(fig, plt, path)


def _save(fig: object, plt: object, path: Path) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=100)  # type: ignore[attr-defined]
    plt.close(fig)  # type: ignore[attr-defined]
    try:
        from PIL import Image
    except ImportError:  # kept as matplotlib wrote it
        return path
    with Image.open(path) as image:
        image.convert("RGB").quantize(colors=256).save(path, optimize=True)
    return path


def generate(out: Path = FIGURES) -> list[Path]:
    """Write every figure into ``out``; their paths, in the order of NAMES."""
    out = Path(out)
    return [
        joint_limit_figure(out / NAMES[0]),
        singular_figure(out / NAMES[1]),
        distance_figure(out / NAMES[2]),
        transition_figure(out / NAMES[3]),
    ]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=FIGURES, help="folder for the PNGs")
    args = parser.parse_args(argv)
    for path in generate(args.out):
        print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
