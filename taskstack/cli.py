"""Command line: ``taskstack run``, ``taskstack check``, ``taskstack list`` (``taskstack --help``).

taskstack run SCENARIO [--sim mujoco|pybullet|integrator] [--robot NAME|PATH [--tool FRAME]] [--out DIR]
taskstack check ROBOT [--sim NAME ...] [--states N]
taskstack list
"""

from __future__ import annotations

import argparse
import os
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

from taskstack.errors import TaskError, TaskstackError

if TYPE_CHECKING:
    from taskstack.faults import Faults


def _run(args: argparse.Namespace) -> int:
    from taskstack.plugins import registry
    from taskstack.scenarios import run_scenario

    interactive = sys.stderr.isatty()
    shown = [-1.0]

    def progress(fraction: float) -> None:
        if interactive:  # one line, rewritten
            end = "\n" if fraction >= 1.0 else ""
            print(
                f"\r  {args.scenario}: {100 * fraction:5.1f} %",
                end=end,
                file=sys.stderr,
                flush=True,
            )
        elif fraction >= 1.0 or fraction - shown[0] >= 0.25:  # a log: a line every quarter
            shown[0] = fraction
            print(f"  {args.scenario}: {100 * fraction:5.1f} %", file=sys.stderr, flush=True)

    from taskstack.robots import load

    robot = load(
        args.robot or registry().scenarios.get_obj(args.scenario).robot,
        tool_frame=args.tool,
        fixed_joints=args.fix,
        repair_inertia=args.repair_inertia,
    )
    if args.figures == "paper":
        from taskstack.scenarios.paper import EXPERIMENTS

        if args.scenario not in EXPERIMENTS:
            raise TaskError(
                f"--figures paper draws the paper's figure of its experiments: "
                f"{', '.join(EXPERIMENTS)}; {args.scenario!r} is not one"
            )
        if args.out is None:
            raise TaskError("--figures paper writes paper.png: give --out DIR")
    faults = _faults(args)
    out: Path | None = None
    stale: list[Path] = []
    if args.out is not None:
        changed = [
            args.dynamics if args.dynamics != "pinocchio" else "",
            "enforced" if args.enforce_torque_limits else "",
            "saturated" if args.saturate else "",
            "faults" if faults is not None else "",
        ]
        name = (
            _checked_name(args.name)
            if args.name is not None
            else "-".join([args.scenario, robot.name, args.sim, *filter(None, changed)])
        )
        out, stale = _fresh_folder(args.out / name, overwrite=args.overwrite)
    result = run_scenario(
        args.scenario,
        simulator=args.sim,
        robot=robot,
        dynamics=args.dynamics,
        duration=args.duration,
        out=out,
        progress=None if args.quiet else progress,
        view=args.view,
        torque_limits="enforce" if args.enforce_torque_limits else "report",
        saturate=args.saturate,
        faults=faults,
        params=_run_params(args.param),
        seed=args.seed,
    )
    files = list(result.files)
    if args.figures == "paper" and out is not None:
        from taskstack.plots import write_report
        from taskstack.scenarios.paper import paper_figure

        paper = paper_figure(result, out / "paper.png")
        figures = [paper, *(f for f in files if f.suffix == ".png")]
        files += [paper, write_report(out, f"{args.scenario} — {robot.name} on {args.sim}",
                                      result.metrics.table(), figures)]  # fmt: skip
    for old in set(stale) - set(files):  # what the previous run wrote and this one did not
        old.unlink(missing_ok=True)
    print(f"scenario {result.scenario} on robot {result.robot}, simulator {result.simulator}")
    print(result.metrics.table())
    for path in dict.fromkeys(files):
        print(f"  wrote {path}")
    return 0


#: The files a run writes, removed from its folder by --overwrite (nothing else is touched).
RUN_FILES = ("log.npz", "log.csv", "metrics.json", "*.png", "report.html")


def _fresh_folder(folder: Path, *, overwrite: bool) -> tuple[Path, list[Path]]:
    """The folder a run writes to, made here (so that two runs never share one), and the files of
    a previous run in it that the new run should replace (``overwrite``: removed once it has
    written its own). Without ``overwrite``, a folder that holds files is kept and the first
    ``folder-2``, ``folder-3``, ... that does not is taken (said on stderr)."""
    folder.parent.mkdir(parents=True, exist_ok=True)
    if overwrite:
        folder.mkdir(exist_ok=True)
        return folder, [old for pattern in RUN_FILES for old in folder.glob(pattern)]
    candidate, k = folder, 1
    while True:
        try:
            candidate.mkdir()
            break
        except FileExistsError:
            if candidate.is_dir() and not any(candidate.iterdir()):
                break  # an empty folder: taken
            k += 1
            candidate = folder.with_name(f"{folder.name}-{k}")
    if candidate != folder:
        print(
            f"taskstack: {folder} holds a run; writing to {candidate} (--overwrite replaces it)",
            file=sys.stderr,
        )
    return candidate, []


def _checked_name(name: str) -> str:
    """A run folder's name given with --name: one path component."""
    if not name or name in (".", "..") or "/" in name or (os.sep != "/" and os.sep in name):
        raise TaskError(f"--name must be a folder name, not a path, got {name!r}")
    return name


def _faults(args: argparse.Namespace) -> Faults | None:
    """The run's Faults from the command line, or None when there are none."""
    from taskstack.faults import Faults

    faults = Faults(
        mass_scale=args.mass_scale,
        q_noise=args.q_noise,
        dq_noise=args.dq_noise,
        delay=args.delay,
        drop=args.drop,
        seed=args.seed,
    )
    return faults if faults != Faults(seed=args.seed) else None


def _run_params(texts: Sequence[str]) -> dict[str, float]:
    """``--param NAME=VALUE`` of a run: one number each (the sweep's grammar, one value)."""
    from taskstack.sweep import Axis

    params = {}
    for text in texts:
        try:
            axis = Axis.parse(text)
        except TaskError:
            axis = None
        if axis is None or len(axis.values) != 1:
            raise TaskError(f"--param takes NAME=VALUE (one number), got {text!r}")
        params[axis.name] = axis.values[0]
    return params


def _sweep(args: argparse.Namespace) -> int:
    from taskstack.sweep import parse_axes, sweep

    axes = parse_axes(args.param)
    name = args.name or "-".join(
        [args.scenario, args.robot if args.robot and "/" not in args.robot else "", args.sim,
         "sweep"]
    ).replace("--", "-")  # fmt: skip
    folder = args.out / _checked_name(name)

    def progress(done: int, total: int) -> None:
        if not args.quiet:
            print(f"\r  {args.scenario}: {done}/{total} points", end="", file=sys.stderr)

    result = sweep(
        args.scenario, axes, seeds=args.seeds, samples=args.samples, simulator=args.sim,
        robot=args.robot, out=folder, executor="ray" if args.ray is not None else "local",
        ray_address=args.ray or None, jobs=args.jobs, metric=args.metric, progress=progress,
    )  # fmt: skip
    if not args.quiet and result.ran:
        print(file=sys.stderr)
    statuses = [row["status"] for row in result.rows]
    counts = ", ".join(f"{statuses.count(s)} {s}" for s in dict.fromkeys(statuses))
    print(f"sweep of {args.scenario}: {len(result.rows)} points ({counts}); ran {result.ran} now")
    for path in (result.csv, *result.figures):
        print(f"  wrote {path}")
    return 0


def _check(args: argparse.Namespace) -> int:
    from taskstack.check import check_robot
    from taskstack.robots import load

    robot = load(args.robot, fixed_joints=args.fix, repair_inertia=args.repair_inertia)
    report = check_robot(robot, simulators=args.sim or None, states=args.states)
    print(report.table())
    return 0 if report.passed else 1


def _list(args: argparse.Namespace) -> int:
    from taskstack.plugins import registry

    reg = registry()
    width = max(
        [len(n) for c in reg.catalogs().values() for n in c] + [len(p.name) for p in reg.plugins]
    )
    for kind, catalog in reg.catalogs().items():
        print(f"{kind}:")
        for name, entry in catalog.items():
            print(f"  {name:<{width}}  {entry.description}  [{entry.plugin}]")
    print("plugins:")
    for info in reg.plugins:
        print(f"  {info.name:<{width}}  {info.module}  ({info.distribution} {info.version})")
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``taskstack`` command."""
    parser = argparse.ArgumentParser(
        prog="taskstack",
        description="Torque control of robot arms with a stack of prioritised tasks (IDVA).",
        epilog=EXAMPLES,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("--version", action="version", version=_version())
    commands = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    run = commands.add_parser(
        "run",
        help="run a scenario in closed loop, write its log and plots",
        description="Run a scenario in closed loop on a simulator; print its metrics and, with\n"
        "--out, write its log, metrics and figures.",
        epilog=RUN_EXAMPLES,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    run.add_argument("scenario", help="scenario name (see taskstack list)")
    run.add_argument(
        "--param", action="append", default=[], metavar="NAME=VALUE",
        help="a scenario parameter (see docs/sweeps.md; repeatable)",
    )  # fmt: skip
    robot_options = run.add_argument_group("robot")
    control = run.add_argument_group("controller")
    simulation = run.add_argument_group("simulation")
    output = run.add_argument_group("output")
    simulation.add_argument("--sim", default="mujoco", help="simulator name (default mujoco)")
    robot_options.add_argument(
        "--robot",
        default=None,
        help="robot name, or the path of a URDF file (default: the scenario's robot)",
    )
    robot_options.add_argument(
        "--tool", default=None, help="the robot's tool frame (default: the robot's, or the last)"
    )
    robot_options.add_argument(
        "--fix",
        action="append",
        default=[],
        metavar="JOINT",
        help="a joint of a URDF file to make fixed (a gripper finger, a mimic joint); repeat",
    )
    robot_options.add_argument(
        "--repair-inertia",
        action="store_true",
        help="repair a URDF file's impossible inertias (reported) instead of refusing it",
    )
    control.add_argument(
        "--dynamics", default="pinocchio", help="controller dynamics backend (default pinocchio)"
    )
    simulation.add_argument(
        "--duration", type=float, default=None, help="seconds (default: scenario's)"
    )
    output.add_argument(
        "--out",
        type=Path,
        default=None,
        help="write log, metrics and plots in a folder under this directory, named "
        "SCENARIO-ROBOT-SIMULATOR and what else differs from the defaults",
    )
    output.add_argument("--name", default=None, help="that folder's name instead")
    output.add_argument(
        "--figures",
        choices=("standard", "paper"),
        default="standard",
        help="'paper' adds paper.png, the analogue of the paper's figure (its scenarios only)",
    )
    output.add_argument(
        "--overwrite",
        action="store_true",
        help="replace the folder's previous run (default: a new folder NAME-2, NAME-3, ...)",
    )
    simulation.add_argument(
        "--view", action="store_true", help="watch live in the viewer (needs a display)"
    )
    output.add_argument("--quiet", action="store_true", help="no progress line")
    control.add_argument(
        "--enforce-torque-limits",
        action="store_true",
        help="keep the torque within the robot's effort limits, lower priorities giving way first",
    )
    simulation.add_argument(
        "--saturate", action="store_true", help="the simulated actuators saturate at those limits"
    )
    faults = run.add_argument_group("faults in the loop (taskstack.faults)")
    faults.add_argument(
        "--mass-scale", type=float, default=1.0, help="scale the simulated links' masses"
    )
    faults.add_argument("--q-noise", type=float, default=0.0, help="noise on q, rad (std)")
    faults.add_argument("--dq-noise", type=float, default=0.0, help="noise on q̇, rad/s (std)")
    faults.add_argument("--delay", type=int, default=0, help="state delay, ticks")
    faults.add_argument("--drop", type=float, default=0.0, help="probability of a dropped tick")
    faults.add_argument(
        "--seed", type=int, default=0, help="seed of the run's random draws (faults, scenario)"
    )
    run.set_defaults(handler=_run)
    sweeping = commands.add_parser(
        "sweep",
        help="run a scenario over a grid or random draws of its parameters and seeds",
        description="Run a scenario at every point of a sweep (the product of the --param\n"
        "values, times --seeds, times --samples random draws) on a local process pool or on\n"
        "Ray; write one row per point to results.csv, and the summary figures. Run again in\n"
        "the same folder, it skips the points already done.",
        epilog=SWEEP_EXAMPLES,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    sweeping.add_argument("scenario", help="scenario name (see taskstack list)")
    sweeping.add_argument(
        "--param", action="append", default=[], metavar="NAME=VALUES",
        help="a swept parameter: a,b,c | start:stop:count | uniform(low,high) (repeatable)",
    )  # fmt: skip
    sweeping.add_argument("--seeds", type=int, default=1, help="seeds per point (default 1)")
    sweeping.add_argument(
        "--samples", type=int, default=1, help="random draws per point (uniform axes; default 1)"
    )
    sweeping.add_argument("--sim", default="mujoco", help="simulator name (default mujoco)")
    sweeping.add_argument("--robot", default=None, help="robot name or URDF path")
    sweeping.add_argument("--out", type=Path, default=Path("sweeps"), help="(default sweeps/)")
    sweeping.add_argument("--name", default=None, help="the sweep's folder name under --out")
    sweeping.add_argument("--jobs", type=int, default=None, help="local workers (default: CPUs)")
    sweeping.add_argument(
        "--ray", nargs="?", const="", default=None, metavar="ADDRESS",
        help="run on Ray: a cluster's ADDRESS, or a local Ray without one",
    )  # fmt: skip
    sweeping.add_argument(
        "--metric", default="max_torque_step", help="the column the figures show"
    )
    sweeping.add_argument("--quiet", action="store_true", help="no progress line")
    sweeping.set_defaults(handler=_sweep)
    check = commands.add_parser(
        "check", help="does every simulator simulate the controller's model of a robot?"
    )
    check.add_argument("robot", help="robot name, or the path of a URDF file")
    check.add_argument(
        "--sim", action="append", default=[], help="a simulator to check (default: every one)"
    )
    check.add_argument("--states", type=int, default=5, help="random states (default 5)")
    check.add_argument("--fix", action="append", default=[], metavar="JOINT", help="as for run")
    check.add_argument("--repair-inertia", action="store_true", help="as for run")
    check.set_defaults(handler=_check)
    listing = commands.add_parser("list", help="list what is registered, and the plugins")
    listing.set_defaults(handler=_list)
    args = parser.parse_args(argv)
    try:
        return args.handler(args)
    except KeyboardInterrupt as exc:  # Ctrl-C: say where the run stopped and what was kept
        print(f"\ntaskstack: interrupted{_stopped(exc)}", file=sys.stderr)
        return 130
    except TaskstackError as exc:
        print(f"taskstack: error: {exc}{_stopped(exc)}", file=sys.stderr)
        return 2


EXAMPLES = """examples:
  taskstack list                                   what is registered (tasks, robots, scenarios)
  taskstack run ramped_lock --out out              a scenario on MuJoCo, its figures in out/
  taskstack run pose_step --sim pybullet --robot path/to/arm.urdf --tool tool0
  taskstack check path/to/arm.urdf                 does every simulator simulate its model?
  taskstack sweep ramped_lock --param lock_ramp=0.1,0.2,0.4 --seeds 3
                                                   a scenario over its parameters, a table

taskstack COMMAND --help says more about each command."""

SWEEP_EXAMPLES = """examples:
  taskstack sweep ramped_lock --param lock_ramp=0.1,0.2,0.4 --param q_noise=0:0.001:3 --seeds 3
  taskstack sweep paper_6_1_potential_field --param eta=0.1:2:5 --param influence=0.04:0.12:5
  taskstack sweep pose_step --param "step_scale=uniform(0.2,1.5)" --samples 100 --ray
  taskstack sweep pose_step --param step_scale=0.5,1 --ray 10.0.0.5:6379      (a Ray cluster)"""

RUN_EXAMPLES = """examples:
  taskstack run ramped_lock --out out
  taskstack run collision --robot panda --sim pybullet --out out
  taskstack run pose_step --robot arm.urdf --fix finger_joint --enforce-torque-limits --out out
  taskstack run self_collision --view                        (needs a display)"""


def _version() -> str:
    """taskstack's version and those of the libraries it runs on (for a bug report)."""
    import importlib.metadata

    def version(distribution: str) -> str:
        try:
            return importlib.metadata.version(distribution)
        except importlib.metadata.PackageNotFoundError:
            return "not installed"

    libraries = ", ".join(
        f"{name} {version(name)}" for name in ("pin", "coal", "mujoco", "pybullet", "numpy")
    )
    return f"taskstack {version('taskstack')} (Python {sys.version.split()[0]}; {libraries})"


def _stopped(exc: BaseException) -> str:
    """Where a run stopped and which partial files were written, if ``exc`` says so."""
    tick = getattr(exc, "stopped_tick", None)
    if tick is None:
        return ""
    text = f" at t = {exc.stopped_time:.6g} s (tick {tick})"  # type: ignore[attr-defined]
    files = getattr(exc, "partial_files", ())
    if files:
        text += "; the ticks that ran are in " + ", ".join(str(path) for path in files)
    return text


if __name__ == "__main__":
    sys.exit(main())
