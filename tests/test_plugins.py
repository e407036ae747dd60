"""Plugin registry: built-ins through entry points, third-party plugins, errors."""

from __future__ import annotations

import importlib.metadata
import types

import numpy as np
import pytest

from taskstack.errors import RegistryError, UnknownNameError
from taskstack.plugins import DISABLE_ENV, build_registry, hookimpl, registry
from taskstack.tasks import JointPosture, Task, TaskBase


def test_builtins_come_through_the_entry_point_group():
    declared = {ep.name: ep.value for ep in importlib.metadata.entry_points(group="taskstack")}
    assert declared["tasks"] == "taskstack.tasks.plugin"
    assert declared["pinocchio"] == "taskstack_pinocchio.plugin"
    assert declared["robots"] == "taskstack_robots.plugin"
    reg = registry()
    assert {p.name for p in reg.plugins} >= {"tasks", "pinocchio", "robots"}
    assert reg.tasks["pose"].plugin == "tasks"
    assert reg.dynamics["pinocchio"].plugin == "pinocchio"
    assert reg.simulators["integrator"].plugin == "pinocchio"
    assert reg.robots["arm6"].plugin == "robots"
    assert set(reg.tasks) >= {"position", "orientation", "pose", "joint_posture"}


class Stiff(JointPosture):
    """A third-party task: a stiffer posture."""

    def __init__(self, **kwargs) -> None:
        super().__init__(kp=900.0, kv=60.0, **kwargs)


def _plugin(**hooks) -> types.ModuleType:
    """A plugin module built on the fly, as a third party's entry point would load it."""
    module = types.ModuleType("thirdparty")
    for name, function in hooks.items():
        setattr(module, name, hookimpl(function))
    return module


def test_third_party_plugin_registers_like_a_builtin():
    def taskstack_register_tasks(registry):
        registry.tasks.add("stiff_posture", Stiff, "posture with kp = 900")

    reg = build_registry([_plugin(taskstack_register_tasks=taskstack_register_tasks)])
    assert reg.tasks.get_obj("stiff_posture") is Stiff
    assert reg.tasks["stiff_posture"].plugin == "thirdparty"
    assert "pose" in reg.tasks  # the built-ins are still there
    task = reg.tasks.get_obj("stiff_posture")(joints=["base_yaw"])
    np.testing.assert_allclose(task.tracking.kp, [900.0])


def test_duplicate_name_names_both_plugins():
    def taskstack_register_tasks(registry):
        registry.tasks.add("pose", Stiff)

    with pytest.raises(
        RegistryError, match="'pose' registered twice: by plugin 'tasks' and by plugin 'thirdparty'"
    ):
        build_registry([_plugin(taskstack_register_tasks=taskstack_register_tasks)])


def test_misspelt_hook_is_rejected():
    def taskstack_register_task(registry):  # missing "s"
        pass

    with pytest.raises(RegistryError, match="unknown hook"):
        build_registry([_plugin(taskstack_register_task=taskstack_register_task)])


def test_unknown_entry_lists_registered_names():
    with pytest.raises(
        UnknownNameError,
        match=r"unknown simulator 'gazebo'; valid simulators: .*'integrator'.*pip install",
    ):
        registry().simulators.get_obj("gazebo")


def test_disable_environment_variable(monkeypatch):
    monkeypatch.setenv(DISABLE_ENV, "robots")
    reg = build_registry()
    assert "arm6" not in reg.robots and "pose" in reg.tasks
    monkeypatch.setenv(DISABLE_ENV, "*")  # only plugins of other distributions are blocked
    assert "arm6" in build_registry().robots


def test_common_plugin_mistakes_are_named():
    """A hook with the wrong argument, a task class without example(), an instance registered
    instead of its class: each names the plugin, the class and the fix."""

    def wrong_argument(reg):
        pass

    with pytest.raises(RegistryError, match=r"plugin 'thirdparty'.*one argument, named registry"):
        build_registry([_plugin(taskstack_register_tasks=wrong_argument)])

    class NoExample(JointPosture):
        example = TaskBase.__dict__["example"]  # TaskBase's own, as if none were written

    class PlainExample(JointPosture):
        def example(self, model):  # @classmethod forgotten
            return JointPosture()

    def register_plain(registry):
        registry.tasks.add("plain_example", PlainExample)

    with pytest.raises(RegistryError, match=r"PlainExample.example must be a classmethod"):
        build_registry([_plugin(taskstack_register_tasks=register_plain)])

    def register_no_example(registry):
        registry.tasks.add("no_example", NoExample)

    with pytest.raises(
        RegistryError,
        match=r"(?s)plugin 'thirdparty' registers task 'no_example': NoExample defines no "
        r"example\(model\).*def example\(cls, model\)",
    ):
        build_registry([_plugin(taskstack_register_tasks=register_no_example)])

    def register_instance(registry):
        registry.tasks.add("posture_instance", JointPosture())

    with pytest.raises(RegistryError, match=r"is not a task class.*the class itself"):
        build_registry([_plugin(taskstack_register_tasks=register_instance)])

    class Unfinished(Task):  # no Jacobian, no drift
        dim = 1

        def error(self, state, t):
            return np.zeros(1)

        @classmethod
        def example(cls, model):
            return cls()

    class Neither(Task):
        dim = 1

        def jacobian(self, state):
            return np.zeros((1, 6))

        def drift(self, state):
            return np.zeros(1)

        @classmethod
        def example(cls, model):
            return cls()

    def register_neither(registry):
        registry.tasks.add("neither", Neither)

    with pytest.raises(RegistryError, match=r"Neither writes neither command\(state, t\) nor"):
        build_registry([_plugin(taskstack_register_tasks=register_neither)])

    def register_abstract(registry):
        registry.tasks.add("unfinished", Unfinished)

    with pytest.raises(
        RegistryError, match=r"Unfinished is abstract: it does not write drift, jacobian"
    ):
        build_registry([_plugin(taskstack_register_tasks=register_abstract)])
