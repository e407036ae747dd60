"""taskstack's pytest plugin (the ``pytest11`` entry point ``taskstack``): fixtures for a plugin's
tests. Loaded by pytest wherever taskstack is installed; it imports taskstack only when a fixture
is used."""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING

import pytest

if TYPE_CHECKING:
    from taskstack.dynamics import DynamicsBackend
    from taskstack.plugins import Registry


@pytest.fixture(scope="session")
def taskstack_registry() -> Registry:
    """The registry, every installed taskstack plugin loaded (yours included, once installed)."""
    from taskstack.plugins import registry

    return registry()


@pytest.fixture(scope="session")
def taskstack_dynamics() -> Callable[..., DynamicsBackend]:
    """``taskstack_dynamics(robot, backend="pinocchio")``: the dynamics of a robot (a registered
    name or a path), made once per session."""
    from taskstack.plugins import registry
    from taskstack.robots import load

    made: dict[tuple[str, str], DynamicsBackend] = {}

    def dynamics(robot: str, backend: str = "pinocchio") -> DynamicsBackend:
        key = (str(robot), backend)
        if key not in made:
            made[key] = registry().dynamics.get_obj(backend)(load(robot))
        return made[key]

    return dynamics
