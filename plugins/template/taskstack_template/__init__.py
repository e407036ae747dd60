"""A taskstack plugin to copy: a task, a robot and a scenario (see README.md)."""

from taskstack_template.task import FrameHeight

__all__ = ["FrameHeight"]
