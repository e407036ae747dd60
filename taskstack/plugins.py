"""Plugin registry: the pluggy hooks through which tasks, robots, dynamics backends and simulators
are registered, and the factory that loads every plugin of the ``taskstack`` entry-point group.

Built-in parts are plugins like any other: ``pyproject.toml`` lists them in the same entry-point group
a third party uses. A plugin module implements any of the hooks of :class:`HookSpecs`::

    from taskstack.plugins import hookimpl

    @hookimpl
    def taskstack_register_tasks(registry):
        registry.tasks.add("my_task", MyTask, "what it does")

and declares itself in its own ``pyproject.toml``::

    [project.entry-points.taskstack]
    my_plugin = "my_package.plugin"

Hooks run once, when the registry is built (:func:`registry`); the control loop never calls a hook.
Environment variable ``TASKSTACK_DISABLE_PLUGINS``: comma-separated entry-point names not to load
(``*`` = every plugin outside the taskstack distribution itself).
"""

from __future__ import annotations

import functools
import importlib.metadata
import inspect
import os
from collections.abc import Callable, Iterable, Iterator, Mapping
from dataclasses import dataclass
from types import ModuleType
from typing import TYPE_CHECKING, Any, Generic, TypeVar

import pluggy

from taskstack.errors import RegistryError, UnknownNameError

if TYPE_CHECKING:
    from taskstack.dynamics import DynamicsBackend
    from taskstack.robots import RobotDescription
    from taskstack.scenarios import Scenario
    from taskstack.simulation import SimulatorBackend
    from taskstack.tasks import TaskBase

PROJECT = "taskstack"
ENTRY_POINT_GROUP = "taskstack"
DISABLE_ENV = "TASKSTACK_DISABLE_PLUGINS"

hookspec = pluggy.HookspecMarker(PROJECT)
hookimpl = pluggy.HookimplMarker(PROJECT)


@dataclass(frozen=True)
class Entry:
    """One registered item.

    Attributes:
        name: the name users select it by.
        obj: the registered object (a Task class, a RobotDescription, a backend factory, ...).
        description: one line for ``taskstack list``.
        plugin: name of the plugin that registered it.
    """

    name: str
    obj: Any
    description: str
    plugin: str


T = TypeVar("T")


class Catalog(Mapping[str, Entry], Generic[T]):
    """Registered items of one kind, by name. Read like a mapping; plugins call :meth:`add`."""

    def __init__(
        self, kind: str, hint: str = "", check: Callable[[str, object], str] | None = None
    ) -> None:
        self.kind = kind
        self._hint = hint
        self._check = check  # what is wrong with an object, "" if nothing
        self._entries: dict[str, Entry] = {}
        self._plugin = "<direct>"

    def add(self, name: str, obj: T, description: str = "") -> None:
        """Register ``obj`` under ``name``; RegistryError if the name is taken."""
        if not isinstance(name, str) or not name:
            raise RegistryError(f"{self.kind} name must be a non-empty string, got {name!r}")
        if name in self._entries:
            raise RegistryError(
                f"{self.kind} {name!r} registered twice: by plugin {self._entries[name].plugin!r} "
                f"and by plugin {self._plugin!r}"
            )
        problem = self._check(name, obj) if self._check is not None else ""
        if problem:
            raise RegistryError(
                f"plugin {self._plugin!r} registers {self.kind} {name!r}: {problem}"
            )
        self._entries[name] = Entry(name, obj, description, self._plugin)

    def get_obj(self, name: str) -> T:
        """The object registered as ``name``; UnknownNameError lists the registered names."""
        try:
            return self._entries[name].obj
        except KeyError:
            raise UnknownNameError(self.kind, name, sorted(self._entries), self._hint) from None

    def __getitem__(self, name: str) -> Entry:
        try:
            return self._entries[name]
        except KeyError:
            raise UnknownNameError(self.kind, name, sorted(self._entries), self._hint) from None

    def __iter__(self) -> Iterator[str]:
        return iter(self._entries)

    def __len__(self) -> int:
        return len(self._entries)


@dataclass(frozen=True)
class PluginInfo:
    """A loaded plugin: its entry-point name, module, and the distribution that ships it."""

    name: str
    module: str
    distribution: str
    version: str


class Registry:
    """Everything the plugins registered, by kind."""

    def __init__(self) -> None:
        self.tasks: Catalog[type[TaskBase]] = Catalog("task", check=_task_problem)
        self.robots: Catalog[RobotDescription] = Catalog("robot")
        self.dynamics: Catalog[Callable[[RobotDescription], DynamicsBackend]] = Catalog(
            "dynamics backend"
        )
        self.simulators: Catalog[Callable[..., SimulatorBackend]] = Catalog(
            "simulator",
            "Simulators other than the built-in integrator come with extras, "
            "e.g. pip install 'taskstack[mujoco]'",
        )
        self.scenarios: Catalog[Scenario] = Catalog("scenario")
        self.plugins: tuple[PluginInfo, ...] = ()

    def catalogs(self) -> dict[str, Catalog[Any]]:
        """The catalogs by hook suffix: tasks, robots, dynamics, simulators, scenarios."""
        return {
            "tasks": self.tasks,
            "robots": self.robots,
            "dynamics": self.dynamics,
            "simulators": self.simulators,
            "scenarios": self.scenarios,
        }


class HookSpecs:
    """The hooks a plugin may implement. Each receives the :class:`Registry` being built."""

    @hookspec
    def taskstack_register_tasks(self, registry: Registry) -> None:
        """Add Task classes: ``registry.tasks.add(name, TaskClass, description)``."""

    @hookspec
    def taskstack_register_robots(self, registry: Registry) -> None:
        """Add robots: ``registry.robots.add(name, RobotDescription, description)``."""

    @hookspec
    def taskstack_register_dynamics(self, registry: Registry) -> None:
        """Add dynamics backends: ``registry.dynamics.add(name, factory(robot) -> DynamicsBackend)``."""

    @hookspec
    def taskstack_register_simulators(self, registry: Registry) -> None:
        """Add simulators: ``registry.simulators.add(name, factory(robot, dt) -> SimulatorBackend)``."""

    @hookspec
    def taskstack_register_scenarios(self, registry: Registry) -> None:
        """Add scenarios: ``registry.scenarios.add(name, Scenario(...), description)``."""


def _task_problem(name: str, obj: object) -> str:
    """What is wrong with a class registered as a task ("" if nothing)."""
    from taskstack.tasks import Task, TaskBase

    if not (isinstance(obj, type) and issubclass(obj, TaskBase)):
        return (
            f"{obj!r} is not a task class; register a subclass of taskstack.tasks.Task (one "
            "block) or TaskGroup (several), the class itself, not an instance"
        )
    missing = sorted(getattr(obj, "__abstractmethods__", ()))
    if missing:
        return (
            f"{obj.__name__} is abstract: it does not write {', '.join(missing)} (a Task writes "
            "jacobian(state), drift(state) and error(state, t) or command(state, t); a "
            "TaskGroup writes parts(state, t))"
        )
    if issubclass(obj, Task) and obj.command is Task.command and obj.error is Task.error:
        return (
            f"{obj.__name__} writes neither command(state, t) nor error(state, t) (from which "
            "the base derives a PD command): write one of them"
        )
    example = inspect.getattr_static(obj, "example")
    if not isinstance(example, classmethod):
        return (
            f"{obj.__name__}.example must be a classmethod: put @classmethod above "
            "def example(cls, model)"
        )
    if example.__func__ is TaskBase.__dict__["example"].__func__:
        return (
            f"{obj.__name__} defines no example(model), which the conformance kit checks it "
            "through; add\n    @classmethod\n    def example(cls, model):\n"
            "        return cls(...)  # valid for the robot model (an unset target holds where it enters)"
        )
    return ""


def build_registry(
    plugins: Iterable[ModuleType | object] = (), *, entry_points: bool = True
) -> Registry:
    """Build a fresh :class:`Registry` from the entry-point plugins and ``plugins`` (given directly).

    Raises RegistryError when a plugin fails to import, implements an unknown hook, or registers a
    name twice.
    """
    manager = pluggy.PluginManager(PROJECT)
    manager.add_hookspecs(HookSpecs)
    infos: list[PluginInfo] = []
    if entry_points:
        for info, module in _entry_point_plugins():
            _register(manager, module, info.name)
            infos.append(info)
    for plugin in plugins:
        name = getattr(plugin, "__name__", None) or type(plugin).__name__
        _register(manager, plugin, name)
        infos.append(PluginInfo(name, name, "<direct>", ""))
    try:
        manager.check_pending()
    except pluggy.PluginValidationError as exc:
        raise RegistryError(f"a taskstack plugin implements an unknown hook: {exc}") from None

    registry = Registry()
    for suffix, catalog in registry.catalogs().items():
        hook_name = f"taskstack_register_{suffix}"
        for plugin_name, _ in manager.list_name_plugin():
            others = [p for n, p in manager.list_name_plugin() if n != plugin_name]
            catalog._plugin = plugin_name
            manager.subset_hook_caller(hook_name, remove_plugins=others)(registry=registry)
        catalog._plugin = "<direct>"
    registry.plugins = tuple(infos)
    return registry


def _register(manager: pluggy.PluginManager, plugin: object, name: str) -> None:
    """Register one plugin; a hook implementation with the wrong arguments is named."""
    try:
        manager.register(plugin, name=name)
    except pluggy.PluginValidationError as exc:
        hooks = ", ".join(f"{h}(registry)" for h in dir(HookSpecs) if h.startswith("taskstack_"))
        told = "; ".join(line.strip() for line in str(exc).splitlines() if line.strip())
        raise RegistryError(
            f"plugin {name!r}: {told}. Every taskstack hook takes one argument, named registry: "
            f"{hooks}"
        ) from None


@functools.cache
def registry() -> Registry:
    """The process-wide registry, built on first use. ``registry.cache_clear()`` rebuilds it."""
    return build_registry()


def _entry_point_plugins() -> Iterator[tuple[PluginInfo, ModuleType]]:
    disabled = {name.strip() for name in os.environ.get(DISABLE_ENV, "").split(",") if name.strip()}
    seen: dict[str, str] = {}
    for ep in sorted(
        importlib.metadata.entry_points(group=ENTRY_POINT_GROUP), key=lambda e: e.name
    ):
        dist = ep.dist.name if ep.dist is not None else "<unknown>"
        if ep.name in disabled or ("*" in disabled and dist != PROJECT):
            continue
        if ep.name in seen:
            if seen[ep.name] == dist:  # the same distribution seen twice on sys.path
                continue
            raise RegistryError(
                f"two distributions declare the taskstack plugin {ep.name!r}: {seen[ep.name]!r} "
                f"and {dist!r}; uninstall one or set {DISABLE_ENV}={ep.name}"
            )
        seen[ep.name] = dist
        try:
            module = ep.load()
        except Exception as exc:
            raise RegistryError(
                f"plugin {ep.name!r} ({ep.value}, from distribution {dist!r}) failed to load: "
                f"{type(exc).__name__}: {exc}. Set {DISABLE_ENV}={ep.name} to skip it."
            ) from exc
        version = ep.dist.version if ep.dist is not None else ""
        yield PluginInfo(ep.name, ep.value, dist, version), module
