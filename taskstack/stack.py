"""Task stacks: an ordered list of priority levels, each holding tasks of equal priority.

    stack = Stack([
        Level([Pose("tool0")], name="main"),
        Level([JointPosture()], name="posture"),      # full rank, lowest (spec §2)
    ])
    stack.insert(Position("link3", target), into="main", over=0.5)       # ramps in over 0.5 s
    stack.remove("position:link3", over=0.5, at=4.0)                      # ramps out from t = 4 s
    stack.add_level(Level(name="guard"), above="main")
    stack.move("posture", to="guard", over=0.5)        # a continuous change of priority
    stack.swap("main", "guard", over=0.5)              # two levels exchange their priorities

The first level is the highest priority. Levels are referred to by object or by name, never by
position. Insertions and removals ramp the task's activation with the C¹ cosine step of spec §4, so
the torque is continuous (IDVA); ``over=0`` switches at once. ``at=None`` starts the ramp at the
next control tick; a removed task leaves the stack once its ramp reaches 0.

A *move* changes a task's priority continuously: at once the task is in both levels, as two
IDVA transitions, ramping out of its old level (h: 1 → 0) while it ramps into the new one
(0 → 1); at the end it is exactly the task inserted at its new level. While it leaves, its old
copy's blocks are named ``"<block>@<old level>"``. A *swap* moves every task of two levels so
that the levels exchange places; the departing copies wait in temporary levels
``"<level>@leaving"`` at the old places, removed when empty.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass
from typing import Literal, NamedTuple

from taskstack.activation import Ramp, SingularFilter
from taskstack.dynamics import DynamicsState, ModelInfo
from taskstack.errors import NonFiniteError, StackError, UnknownNameError
from taskstack.tasks.base import Task, TaskBase

#: Default insertion/removal ramp duration, s.
DEFAULT_RAMP = 1.0


class _Pending(NamedTuple):
    """A move or swap not begun: ``begin(t)`` runs at the first tick at or after ``start``."""

    start: float | None
    begin: Callable[[float], None]
    what: str
    task: str | None  # the task a move moves; None for a swap


@dataclass
class _Entry:
    task: TaskBase
    ramp: Ramp | None  # None: steadily on (h = 1)
    removing: bool = False
    inserted: bool = False  # on_insert called (at its first tick with a ramp above 0)
    leaving: str | None = None  # a moved task's old copy: the level it leaves (names its blocks)

    def value(self, t: float) -> float:
        return 1.0 if self.ramp is None else self.ramp.value(t)


def _arrival(over: float, start: float | None) -> Ramp:
    """The ramp of a moved task into its new level."""
    return Ramp(1.0, over, h_from=0.0, start=start)


class ActiveTask(NamedTuple):
    """A task of a level at one tick, with the activation its stack ramp gives it; ``suffix``
    is "" or, for the old copy of a task being moved, ``"@<old level>"``, appended to its block
    names."""

    task: TaskBase
    ramp: float
    suffix: str = ""


class Level:
    """Tasks of equal priority. ``name`` identifies the level in a stack (default ``level<k>``).

    ``singular``: how the level's near-singular directions are handled (spec §6).
        ``"auto"`` (default): faded when a task of the level asks for it (every frame task unless
        built with ``singular=False``), thresholds derived from the robot
        (:mod:`taskstack.singularity`); otherwise inverted as they come.
        A SingularFilter: faded with these thresholds, in the level's own units (1/kg for
        positions, 1/(kg·m²) for orientations), robot specific.
        None: never faded (a direction is dropped only when it has lost its rank).
    """

    def __init__(
        self,
        tasks: Iterable[TaskBase] = (),
        *,
        name: str | None = None,
        singular: SingularFilter | Literal["auto"] | None = "auto",
    ) -> None:
        auto = isinstance(singular, str) and singular == "auto"
        if not (auto or singular is None or isinstance(singular, SingularFilter)):
            raise StackError(f"singular must be 'auto', a SingularFilter or None, got {singular!r}")
        self.singular = singular
        if isinstance(tasks, TaskBase):
            tasks = [tasks]
        if name is not None and (not isinstance(name, str) or not name):
            raise StackError(f"a level name must be a non-empty string, got {name!r}")
        self.name = name
        self._owner: Stack | None = None
        self._leaving_from: str | None = None  # a swap's temporary level: the level it was
        self._entries: list[_Entry] = []
        for task in tasks:
            if not isinstance(task, TaskBase):
                raise StackError(f"a Level holds Task objects, got {task!r}")
            self._entries.append(_Entry(task, None))

    @property
    def tasks(self) -> tuple[TaskBase, ...]:
        """The tasks currently in the level (including those ramping in or out)."""
        return tuple(entry.task for entry in self._entries)

    def __repr__(self) -> str:
        return f"Level({[t.name for t in self.tasks]}, name={self.name!r})"


class Stack:
    """An ordered list of :class:`Level`, highest priority first, of any depth."""

    def __init__(self, levels: Iterable[Level | Iterable[TaskBase]]) -> None:
        self._levels: list[Level] = []
        self._model: ModelInfo | None = None
        self._frames: tuple[int, ...] | None = None  # cache, reset whenever the tasks change
        self._now: float | None = None  # time of the last tick seen by active()
        self._pending: list[_Pending] = []  # moves and swaps not begun yet
        #: Counts the changes of which tasks are where and fully in (what caches key on).
        self.version = 0
        for level in levels:
            self._append(level if isinstance(level, Level) else Level(level))
        if not self._levels:
            raise StackError("a Stack needs at least one Level")

    # -- reading --------------------------------------------------------------------------------
    @property
    def levels(self) -> tuple[Level, ...]:
        """The levels, highest priority first."""
        return tuple(self._levels)

    @property
    def tasks(self) -> tuple[TaskBase, ...]:
        """Every task in the stack, by priority (a task being moved once, at its new level)."""
        return tuple(
            entry.task for level in self._levels for entry in level._entries if not entry.leaving
        )

    def level(self, level: Level | str) -> Level:
        """The level given by object or name; UnknownNameError lists the levels."""
        if isinstance(level, Level):
            if level not in self._levels:
                raise StackError(f"{level!r} is not in this stack")
            return level
        for candidate in self._levels:
            if candidate.name == level and candidate._leaving_from is None:
                return candidate
        names = [  # every level of a stack is named; a swap's temporary ones are not addressable
            lv.name for lv in self._levels if lv.name is not None and lv._leaving_from is None
        ]
        raise UnknownNameError("level", str(level), names)

    def task(self, name: str) -> TaskBase:
        """The task called ``name``; UnknownNameError lists the task names."""
        return self._find(name)[1].task

    def level_of(self, task: TaskBase | str) -> Level:
        """The level holding ``task``."""
        return self._find(task)[0]

    def steady_tasks_above(self, level: Level | str) -> tuple[Task, ...]:
        """The single-block, non-additive tasks fully in (not ramping) in the levels above
        ``level``: what its automatic singular filter is measured against."""
        index = self._levels.index(self.level(level))
        return tuple(
            entry.task
            for above in self._levels[:index]
            for entry in above._entries
            if entry.ramp is None and isinstance(entry.task, Task) and not entry.task.additive
        )

    def frames(self) -> tuple[int, ...]:
        """Frame ids read by the bound tasks (sorted, unique)."""
        if self._frames is None:
            self._frames = tuple(sorted({fid for task in self.tasks for fid in task.frames()}))
        return self._frames

    # -- changing -------------------------------------------------------------------------------
    def add_level(
        self,
        level: Level | str,
        *,
        above: Level | str | None = None,
        below: Level | str | None = None,
    ) -> Level:
        """Add a level (a Level or a name for a new empty one) above or below an existing level;
        at the bottom when neither is given. Its tasks switch on at once (add an empty level and
        ``insert`` into it to ramp them in)."""
        new = level if isinstance(level, Level) else Level(name=level)
        if above is not None and below is not None:
            raise StackError("give at most one of above= and below=")
        if above is not None:
            index = self._levels.index(self.level(above))
        elif below is not None:
            index = self._levels.index(self.level(below)) + 1
        else:
            index = len(self._levels)
        self._append(new, index)
        return new

    def insert(
        self,
        task: TaskBase,
        into: Level | str,
        *,
        over: float = DEFAULT_RAMP,
        at: float | None = None,
    ) -> None:
        """Add ``task`` to level ``into``, its activation ramping 0 → 1 over ``over`` s from ``at``
        (None: the next tick)."""
        if not isinstance(task, TaskBase):
            raise StackError(f"only Task objects can be inserted, got {task!r}")
        level = self.level(into)
        self._check_new_names([task])
        start = self._check_start(at)
        if self._model is not None:
            task.bind(self._model)
        level._entries.append(_Entry(task, Ramp(1.0, over, h_from=0.0, start=start)))
        self._changed()

    def remove(
        self, task: TaskBase | str, *, over: float = DEFAULT_RAMP, at: float | None = None
    ) -> None:
        """Ramp ``task`` (object or name) out over ``over`` s from ``at`` (None: the next tick); it
        leaves the stack when its activation reaches 0. A task still ramping in ramps out from its
        current activation. A move of the task that has not begun is cancelled."""
        _, entry = self._find(task)
        if entry.removing:
            raise StackError(f"task {entry.task.name!r} is already being removed")
        self._pending = [p for p in self._pending if p.task != entry.task.name]
        entry.ramp = Ramp(0.0, over, h_from=1.0, start=self._check_start(at), previous=entry.ramp)
        entry.removing = True
        self._changed()

    def move(
        self,
        task: TaskBase | str,
        to: Level | str,
        *,
        over: float = DEFAULT_RAMP,
        at: float | None = None,
    ) -> None:
        """Move ``task`` (object or name) to level ``to``, continuously: from ``at`` (None: the
        next tick) its activation ramps 0 → 1 in ``to`` over ``over`` s while its copy in the
        old level, named ``"<block>@<old level>"``, ramps out from where it is; at the end the
        task is exactly as if inserted into ``to``. ``over=0`` moves it at once. Until ``at``
        nothing changes; a move scheduled for later is checked again when it starts (the task
        must still be in the stack, not being removed, and not in ``to``)."""
        name = self._find(task)[1].task.name
        new = self.level(to)
        start = self._check_start(at)
        Ramp(1.0, over)  # checks the duration now

        def begin(t: float) -> None:
            level, entry = self._find(name)
            if new is level:
                raise StackError(f"task {name!r} is already in level {level.name!r}")
            if entry.removing:
                raise StackError(f"task {name!r} is being removed; it cannot be moved")
            if new not in self._levels:
                raise StackError(f"level {new.name!r} is no longer in the stack")
            if any(e.task is entry.task and e.leaving == level.name for e in level._entries):
                raise StackError(
                    f"a copy of task {name!r} is still leaving level {level.name!r}; move it "
                    "again once that copy has left"
                )
            if not entry.inserted and entry.value(t) == 0.0:  # its insertion has not begun:
                level._entries.remove(entry)  # it moves whole, its own ramp with it
                new._entries.append(entry)
                self._changed()
                return
            self._leave(entry, str(level.name), over, start)
            new._entries.append(_Entry(entry.task, _arrival(over, start), inserted=entry.inserted))
            self._changed()

        self._schedule(start, begin, f"move of task {name!r} to level {new.name!r}", name)

    def swap(
        self, a: Level | str, b: Level | str, *, over: float = DEFAULT_RAMP, at: float | None = None
    ) -> None:
        """Exchange the priorities of levels ``a`` and ``b``, continuously: from ``at`` (None: the
        next tick) each of their tasks moves (see :meth:`move`) to the other level's place, over
        ``over`` s. The Level objects and names go with their tasks; the old copies ramp out in
        temporary levels ``"<level>@leaving"`` left at the old places (just above the arriving
        level), which go once empty."""
        first, second = self.level(a), self.level(b)
        if first is second:
            raise StackError(f"swap needs two different levels, got {first.name!r} twice")
        start = self._check_start(at)
        Ramp(1.0, over)

        def begin(t: float) -> None:
            for level in (first, second):
                if level not in self._levels:
                    raise StackError(f"level {level.name!r} is no longer in the stack")
                if any(lv._leaving_from == level.name for lv in self._levels):
                    raise StackError(
                        f"level {level.name!r} is still being swapped; swap it again once its "
                        "leaving copies have gone"
                    )
                if any(e.removing for e in level._entries):
                    raise StackError(
                        f"level {level.name!r} has tasks being removed or moved; swap it once "
                        "they have left"
                    )
            i, j = self._levels.index(first), self._levels.index(second)
            ghosts = []
            for level in (first, second):
                ghost = Level(name=f"{level.name}@leaving", singular=level.singular)
                ghost._leaving_from, ghost._owner = str(level.name), self
                for entry in level._entries:
                    self._leave(entry, str(level.name), over, start)
                    ghost._entries.append(entry)
                level._entries = [
                    _Entry(e.task, _arrival(over, start), inserted=e.inserted)
                    for e in ghost._entries
                ]
                ghosts.append(ghost)
            # first's tasks arrive at second's place and vice versa, below the departing copies
            self._levels[i], self._levels[j] = second, first
            self._levels.insert(max(i, j), ghosts[1] if i < j else ghosts[0])
            self._levels.insert(min(i, j), ghosts[0] if i < j else ghosts[1])
            self._changed()

        self._schedule(start, begin, f"swap of levels {first.name!r} and {second.name!r}")

    def bind(self, model: ModelInfo) -> None:
        """Bind every task to ``model`` (and every task inserted later). Called by the Controller."""
        for task in self.tasks:
            task.bind(model)
        self._model = model

    def advance(self, t: float) -> None:
        """Move the stack to the control tick at ``t``, s: ramps waiting for "the next tick" start
        now, tasks whose removal has finished leave, tasks fully in lose their ramp. Called once per
        tick by the Controller, before :meth:`active`."""
        if not math.isfinite(t):
            raise NonFiniteError(f"time must be finite, got {t}")
        self._now = t
        due = [p for p in self._pending if p.start is None or p.start <= t]
        if due:  # moves and swaps whose time has come start now, in the order they were asked
            self._pending = [p for p in self._pending if p not in due]
            for _, begin, what, _task in due:
                try:
                    begin(t)
                except StackError as exc:
                    raise StackError(f"the {what} could not start at t = {t} s: {exc}") from None
        for level in self._levels:
            for entry in list(level._entries):
                if entry.ramp is None:
                    continue
                entry.ramp.begin(t)
                if entry.ramp.finished(t):
                    if entry.removing:
                        level._entries.remove(entry)
                        self._changed()
                    else:
                        entry.ramp = None  # fully in
                        self._changed()
        if any(lv._leaving_from is not None and not lv._entries for lv in self._levels):
            self._levels = [  # a swap's temporary levels go once their tasks have left
                lv for lv in self._levels if lv._leaving_from is None or lv._entries
            ]
            self._changed()

    def enter(self, state: DynamicsState, t: float) -> None:
        """Call :meth:`~taskstack.tasks.TaskBase.on_insert` of every task at its first tick in the
        stack (its ramp above 0 at ``t``), where it captures a target left unset; a task already
        in whose target was unset since (``set_target(None)``) holds where it is now. Called once
        per tick by the Controller, with the tick's state, before the tasks are evaluated."""
        for level in self._levels:
            for entry in level._entries:
                if entry.value(t) > 0.0:
                    if not entry.inserted:
                        entry.task.on_insert(state, t)
                        entry.inserted = True
                    elif not entry.task.has_target:
                        entry.task.set_target_from_configuration(state)

    def active(self, t: float) -> list[list[ActiveTask]]:
        """Per level, the tasks with their ramp activation at time ``t``, s (a pure query; ramps
        not yet started by :meth:`advance` hold their starting value)."""
        if not math.isfinite(t):
            raise NonFiniteError(f"time must be finite, got {t}")
        return [
            [
                ActiveTask(entry.task, entry.value(t), f"@{entry.leaving}" if entry.leaving else "")
                for entry in level._entries
            ]
            for level in self._levels
        ]

    # -- internals ------------------------------------------------------------------------------
    @staticmethod
    def _leave(entry: _Entry, level: str, over: float, start: float | None) -> None:
        """Make ``entry`` the departing copy of a move out of ``level``: it ramps out from its
        current activation."""
        entry.ramp = Ramp(0.0, over, h_from=1.0, start=start, previous=entry.ramp)
        entry.removing, entry.leaving = True, level

    def _changed(self) -> None:
        """The tasks or their places changed: frames and caches are stale."""
        self._frames = None
        self.version += 1

    def _schedule(
        self,
        start: float | None,
        begin: Callable[[float], None],
        what: str,
        task: str | None = None,
    ) -> None:
        """Run ``begin(t)`` at the first tick t at or after ``start`` (None: the next tick);
        ``task``: the task it moves (None: a swap)."""
        self._pending.append(_Pending(start, begin, what, task))

    def _check_start(self, at: float | None) -> float | None:
        if at is None:
            return None
        try:
            start = float(at)
        except (TypeError, ValueError):
            raise StackError(
                f"at must be a time in s or None (the next tick), got {at!r}"
            ) from None
        if not math.isfinite(start):
            raise StackError(f"at must be a finite time in s or None, got {start}")
        if self._now is not None and start < self._now:
            raise StackError(
                f"at={start} s is before the last control tick ({self._now} s); a ramp cannot start "
                "in the past: pass at=None to start at the next tick"
            )
        return start

    def _append(self, level: Level, index: int | None = None) -> None:
        if level in self._levels:
            raise StackError(f"{level!r} is already in the stack")
        if level._owner is not None:
            raise StackError(f"{level!r} already belongs to another stack; create a new Level")
        if level.name is None:
            taken = {lv.name for lv in self._levels}
            level.name = next(
                f"level{k}" for k in range(len(taken) + 1) if f"level{k}" not in taken
            )
        elif level.name in {lv.name for lv in self._levels}:
            raise StackError(f"a level named {level.name!r} is already in the stack")
        self._check_new_names(level.tasks)
        if self._model is not None:
            for task in level.tasks:
                task.bind(self._model)
        self._levels.insert(len(self._levels) if index is None else index, level)
        level._owner = self
        self._changed()

    def _check_new_names(self, tasks: Iterable[TaskBase]) -> None:
        names = [task.name for task in self.tasks]
        for task in tasks:
            if task in self.tasks:
                raise StackError(f"task {task.name!r} is already in the stack")
            if task.name in names:
                raise StackError(
                    f"a task named {task.name!r} is already in the stack; pass name= to tell "
                    "them apart"
                )
            names.append(task.name)

    def _find(self, task: TaskBase | str) -> tuple[Level, _Entry]:
        for level in self._levels:
            for entry in level._entries:
                if not entry.leaving and (entry.task is task or entry.task.name == task):
                    return level, entry
        raise UnknownNameError(
            "task", getattr(task, "name", str(task)), [t.name for t in self.tasks]
        )

    def __iter__(self) -> Iterator[Level]:
        return iter(self._levels)

    def __repr__(self) -> str:
        return f"Stack({self._levels})"
