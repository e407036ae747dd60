"""Watching a run live: the simulator's viewer, synced every control tick at real-time pace."""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Protocol

from taskstack.controller import TorqueRecord
from taskstack.errors import TaskError
from taskstack.simulation import SimulatorBackend


class Viewer(Protocol):
    """What a simulator's ``launch_viewer()`` returns (MuJoCo's passive viewer handle)."""

    def sync(self) -> None:
        """Show the simulation's current state."""
        ...

    def close(self) -> None:
        """Close the window."""
        ...


def live_view(simulator: SimulatorBackend) -> tuple[Viewer, Callable[[TorqueRecord], None]]:
    """Open ``simulator``'s viewer (``launch_viewer()``; it raises if there is no display) and
    return it with an ``on_tick`` callback that syncs it and sleeps so that simulated time keeps
    pace with the wall clock."""
    launch = getattr(simulator, "launch_viewer", None)
    if launch is None:
        raise TaskError(
            f"simulator {type(simulator).__name__} has no viewer; watch a run with --sim mujoco"
        )
    viewer: Viewer = launch()
    start = time.perf_counter()

    def on_tick(record: TorqueRecord) -> None:
        viewer.sync()
        ahead = record.time - (time.perf_counter() - start)
        if ahead > 0:
            time.sleep(ahead)

    return viewer, on_tick
