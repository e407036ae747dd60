"""Stacks: levels by name, insertion and removal with ramps, binding, errors."""

from __future__ import annotations

import pytest

from taskstack.errors import NonFiniteError, StackError, UnknownFrameError, UnknownNameError
from taskstack.stack import Level, Stack
from taskstack.tasks import JointPosture, Pose, Position


def _h(stack: Stack, t: float) -> dict[str, float]:
    stack.advance(t)
    return {item.task.name: item.ramp for row in stack.active(t) for item in row}


def test_active_is_a_pure_query():
    stack = Stack([[JointPosture()]])
    stack.insert(Position("tool0"), into="level0", over=1.0)
    before = [[(i.task.name, i.ramp) for i in row] for row in stack.active(3.0)]
    assert before == [[("posture", 1.0), ("position:tool0", 0.0)]]  # not started: no tick yet
    assert [[(i.task.name, i.ramp) for i in row] for row in stack.active(3.0)] == before
    stack.advance(1.0)  # the first tick starts the ramp
    assert _h(stack, 1.5)["position:tool0"] == pytest.approx(0.5)


def test_levels_by_name_and_order():
    stack = Stack([Level([Pose("tool0")], name="main"), [JointPosture()]])
    assert [lv.name for lv in stack.levels] == ["main", "level0"]
    guard = stack.add_level("guard", above="main")
    stack.add_level(Level(name="low"), below="level0")
    assert [lv.name for lv in stack.levels] == ["guard", "main", "level0", "low"]
    assert stack.level("guard") is guard
    with pytest.raises(UnknownNameError, match="'guard', 'main', 'level0', 'low'"):
        stack.level("top")
    with pytest.raises(StackError, match="already in the stack"):
        stack.add_level("main")


def test_insert_and_remove_ramp_and_leave(dynamics):
    stack = Stack([Level([JointPosture()], name="posture")])
    stack.bind(dynamics.model)
    extra = Position("tool0")
    stack.insert(extra, into="posture", over=0.5, at=1.0)
    assert _h(stack, 0.9)["position:tool0"] == 0.0
    assert _h(stack, 1.25)["position:tool0"] == pytest.approx(0.5)
    assert _h(stack, 1.6)["position:tool0"] == 1.0
    assert extra.frames() == (dynamics.model.frame_id("tool0"),)  # bound at insertion
    stack.remove("position:tool0", over=0.5)  # starts at the next tick
    assert _h(stack, 2.0)["position:tool0"] == 1.0
    assert _h(stack, 2.25)["position:tool0"] == pytest.approx(0.5)
    assert "position:tool0" not in _h(stack, 2.5)
    assert stack.tasks == (stack.task("posture"),)


def test_removal_during_insertion_starts_from_current_value(dynamics):
    stack = Stack([[JointPosture()]])
    stack.insert(Position("tool0"), into="level0", over=1.0, at=0.0)
    stack.remove("position:tool0", over=1.0, at=0.5)
    assert _h(stack, 0.5)["position:tool0"] == pytest.approx(0.5)
    assert _h(stack, 1.0)["position:tool0"] == pytest.approx(0.25)
    with pytest.raises(StackError, match="already being removed"):
        stack.remove("position:tool0")


def test_errors(dynamics):
    stack = Stack([[JointPosture()]])
    with pytest.raises(StackError, match="pass name="):
        stack.insert(JointPosture(), into="level0")
    with pytest.raises(UnknownNameError, match="valid tasks: 'posture'"):
        stack.remove("pose")
    with pytest.raises(StackError, match="at least one Level"):
        Stack([])
    stack.bind(dynamics.model)
    with pytest.raises(UnknownFrameError):
        stack.insert(Position("nowhere"), into="level0")
    assert len(stack.tasks) == 1  # a task that fails to bind is not inserted


def test_schedule_validation():
    stack = Stack([[JointPosture()]])
    stack.advance(2.0)  # the controller has ticked at t = 2 s
    with pytest.raises(StackError, match="before the last control tick"):
        stack.insert(Position("tool0"), into="level0", at=1.0)
    with pytest.raises(StackError, match="finite time"):
        stack.insert(Position("tool0"), into="level0", at=float("nan"))
    with pytest.raises(StackError, match="at must be a time in s"):
        stack.remove("posture", at="soon")
    with pytest.raises(NonFiniteError, match="time must be finite"):
        stack.advance(float("inf"))


def test_a_level_belongs_to_one_stack():
    level = Level([JointPosture()], name="shared")
    Stack([level])
    with pytest.raises(StackError, match="another stack"):
        Stack([level])
    with pytest.raises(StackError, match="non-empty string"):
        Level(name=3)


def test_move_ramps_out_of_one_level_into_another_and_leaves(dynamics):
    lock = JointPosture(joints=["base_yaw"], name="lock")
    stack = Stack([Level(name="top"), Level([Pose("tool0")], name="main"),
                   Level([lock], name="low")])  # fmt: skip
    stack.bind(dynamics.model)
    stack.move(lock, to="top", over=0.5, at=1.0)
    stack.advance(0.9)
    before = {i.task.name + i.suffix: i.ramp for row in stack.active(0.9) for i in row}
    assert before == {"lock": 1.0, "pose:tool0": 1.0}  # scheduled: nothing changes before 1 s
    assert stack.level_of("lock").name == "low"
    stack.advance(1.25)
    assert stack.level_of("lock").name == "top" and stack.tasks.count(lock) == 1
    rows = stack.active(1.25)
    assert [(i.task.name, i.suffix, round(i.ramp, 6)) for row in rows for i in row] == [
        ("lock", "", 0.5), ("pose:tool0", "", 1.0), ("lock", "@low", 0.5)
    ]  # fmt: skip
    stack.advance(1.6)
    assert [[(i.task.name, i.ramp) for i in row] for row in stack.active(1.6)] == [
        [("lock", 1.0)], [("pose:tool0", 1.0)], []
    ]
    stack.move("lock", to="top")  # checked when it starts, at the next tick
    with pytest.raises(StackError, match=r"the move of task 'lock' to level 'top' could not "
                       r"start at t = 1.7 s: task 'lock' is already in level 'top'"):  # fmt: skip
        stack.advance(1.7)
    stack.remove("lock", over=0.5)
    stack.move("lock", to="low")
    with pytest.raises(StackError, match="is being removed; it cannot be moved"):
        stack.advance(1.8)
    with pytest.raises(UnknownNameError, match="'top', 'main', 'low'"):
        stack.move("pose:tool0", to="guard")


def test_swap_exchanges_two_levels_through_temporary_ones(dynamics):
    lock, pose = JointPosture(joints=["base_yaw"], name="lock"), Pose("tool0")
    top, main = Level([lock], name="top"), Level([pose], name="main")
    stack = Stack([top, main, Level([JointPosture()], name="posture")])
    stack.bind(dynamics.model)
    stack.swap("top", "main", over=0.5, at=1.0)
    stack.advance(0.5)
    assert [lv.name for lv in stack.levels] == ["top", "main", "posture"]  # not yet
    stack.advance(1.0)
    names = [lv.name for lv in stack.levels]
    assert names == ["top@leaving", "main", "main@leaving", "top", "posture"]  # old copies above
    with pytest.raises(UnknownNameError):
        stack.level("top@leaving")  # internal: not addressable
    stack.advance(1.25)
    active = {i.task.name + i.suffix: i.ramp for row in stack.active(1.25) for i in row}
    assert active == pytest.approx({"lock@top": 0.5, "pose:tool0": 0.5, "lock": 0.5,
                                    "pose:tool0@main": 0.5, "posture": 1.0})  # fmt: skip
    stack.advance(1.6)
    assert stack.levels == (main, top, stack.level("posture"))  # the Level objects moved
    assert stack.level_of("pose:tool0") is main and stack.level_of("lock") is top
    with pytest.raises(StackError, match="two different levels"):
        stack.swap("top", "top")


def test_a_move_before_the_insertion_begins_moves_the_task_whole_and_copies_are_unique(dynamics):
    x = JointPosture(joints=["base_yaw"], name="x")
    stack = Stack([Level(name="a"), Level(name="b"), Level([JointPosture()], name="p")])
    stack.bind(dynamics.model)
    stack.insert(x, "a", over=0.5, at=5.0)
    stack.move("x", to="b", over=0.5)
    stack.advance(0.5)
    rows = {lv.name: [(i.task.name + i.suffix, i.ramp) for i in row]
            for lv, row in zip(stack.levels, stack.active(0.5), strict=True)}  # fmt: skip
    assert rows == {"a": [], "b": [("x", 0.0)], "p": [("posture", 1.0)]}  # still due at 5 s
    stack.advance(5.6)
    stack.move("x", to="a", over=1.0)  # "x@b" leaves b
    stack.advance(5.7)
    stack.move("x", to="b", over=1.0)  # "x@a" leaves a
    stack.advance(5.8)
    stack.move("x", to="a", over=1.0)  # b again, while "x@b" is still leaving it
    with pytest.raises(StackError, match="a copy of task 'x' is still leaving level 'b'"):
        stack.advance(5.9)


def test_removing_a_task_cancels_its_move_not_begun(dynamics):
    """A move scheduled for later, then the task removed: the move is dropped (it would find the
    task gone or leaving), the task ramps out where it is; another task's move still happens."""
    lock = JointPosture(joints=["base_yaw"], name="lock")
    other = JointPosture(joints=["wrist_pitch"], name="other")
    stack = Stack([Level(name="top"), Level([Pose("tool0")], name="main"),
                   Level([lock, other], name="low")])  # fmt: skip
    stack.bind(dynamics.model)
    stack.move(lock, to="top", over=0.2, at=1.0)
    stack.move(other, to="top", over=0.2, at=1.0)
    stack.advance(0.5)
    stack.remove(lock, over=0.2)
    for t in (0.6, 0.8, 1.0, 1.1, 1.3):
        stack.advance(t)  # no error at 1.0, when the cancelled move was due
    names = [[i.task.name + i.suffix for i in row] for row in stack.active(1.3)]
    assert names == [["other"], ["pose:tool0"], []]
