"""Registers the shipped scenarios through the same hook a plugin's scenarios use."""

from __future__ import annotations

from taskstack.plugins import Registry, hookimpl
from taskstack.scenarios.builtin import POSE_STEP, PRIORITY_MOVE, RAMPED_LOCK
from taskstack.scenarios.collision import COLLISION
from taskstack.scenarios.paper import register as register_paper_scenarios
from taskstack.scenarios.self_collision import SELF_COLLISION


@hookimpl
def taskstack_register_scenarios(registry: Registry) -> None:
    """Add ``pose_step``, ``ramped_lock``, ``priority_move``, ``collision`` and
    ``self_collision``."""
    registry.scenarios.add("pose_step", POSE_STEP, POSE_STEP.summary)
    registry.scenarios.add("ramped_lock", RAMPED_LOCK, RAMPED_LOCK.summary)
    registry.scenarios.add("priority_move", PRIORITY_MOVE, PRIORITY_MOVE.summary)
    registry.scenarios.add("collision", COLLISION, COLLISION.summary)
    registry.scenarios.add("self_collision", SELF_COLLISION, SELF_COLLISION.summary)
    register_paper_scenarios(registry)  # the paper_6_* experiments of Han & Park 2013, Sec. 6
