"""The options of a MiniGrid env, built from its full state, and the high level's view of that state.

Every option reads ``env.unwrapped`` (through :mod:`skillworks.tasks.minigrid.state`) — never the
agent's image — for its initiation set and its termination, and each termination is the subgoal's
predicate, ``β_o(s) = 1[subgoal holds in s]``, exactly:

=======================  ===========================================  ==========================================
option                   initiation ``I_o``                            termination: ``β_o(s) = 1`` iff
=======================  ===========================================  ==========================================
``go to goal``           the goal is in ``A(s)``, agent not on it       ``agent_pos`` is the goal's cell
``go to key``            hands empty, a key in ``A(s)``, not faced      the agent faces that key
``pick up key``          hands empty, the agent faces a key             ``carrying`` is a key
``go to closed door``    a closed door next to ``A(s)``, not faced      the agent faces that door
``open door``            faces a closed door it can open (unlocked,     that door ``is_open``
                         or locked and carrying a key of its colour)
``go to open door``      an open door next to ``A(s)``, not faced       the agent faces that door
``pass door``            faces an open door                             ``agent_pos`` is the cell beyond the door
``go to opening k``      opening ``k`` is next to ``A(s)``, agent not   ``agent_pos`` is opening ``k``
                         on it (``k < 4``, openings in row-major order)
``turn``                 no other option may start                      after its one step (``left``)
=======================  ===========================================  ==========================================

``A(s)`` is the set of the agent's rooms (:func:`~skillworks.tasks.minigrid.state.agent_rooms`).  A
"go to" option fixes its target when it starts; its policy is the learned
:class:`~skillworks.tasks.minigrid.skills.NavigationSkill` toward that target (``reach`` for the goal,
an opening and the cell beyond a door; ``face`` for a key and a door).  ``pick up key`` and
``open door`` run MiniGrid's ``pickup`` and ``toggle`` once (``time_limit=1``: their initiation sets
guarantee the subgoal holds after it).  A "go to" option that has not reached its target after
``time_limit`` steps stops there (its subgoal unmet; the high level sees where it is).

:class:`HighLevelState` is the high level's observation: the agent's place (its room when the task's
rooms have fixed numbers, an opening, a door), the goal's room, and eight bits of the state that the
options' initiation sets read.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
from gymnasium import spaces

from minigrid.core.actions import Actions
from minigrid.core.constants import DIR_TO_VEC
from options.option import Option

from . import state
from .skills import NavigationSkill
from .world import TaskSpec

__all__ = ["GoTo", "Interact", "minigrid_options", "HighLevelState", "N_OPENINGS", "OPTION_NAMES"]

N_OPENINGS = 4
"""Opening slots among the options (the four rooms have four openings)."""
OPTION_NAMES = ("go to goal", "go to key", "pick up key", "go to closed door", "open door", "go to open door",
                "pass door",
                *(f"go to opening {k}" for k in range(N_OPENINGS)), "turn")

Resolver = Callable[[Any], "state.Cell | None"]


def _pos(env: Any) -> state.Cell:
    return int(env.unwrapped.agent_pos[0]), int(env.unwrapped.agent_pos[1])


class GoTo(Option):
    """A "go to" option: ``resolve(env)`` names the target (``None``: the option cannot start), the
    learned skill drives toward it in ``mode``, and it terminates exactly when
    :meth:`NavigationSkill.reached` holds for that target."""

    def __init__(self, name: str, env: Any, skill: NavigationSkill, mode: str, resolve: Resolver, time_limit: int):
        super().__init__(name, time_limit=time_limit)
        self.env, self.skill, self.mode, self.resolve = env, skill, mode, resolve
        self.target: state.Cell | None = None

    def initiation(self, obs: Any) -> bool:
        t = self.resolve(self.env)
        return t is not None and not NavigationSkill.reached(self.env, t, self.mode)

    def reset(self, obs: Any) -> None:
        self.target = self.resolve(self.env)

    def policy(self, obs: Any) -> int:
        return self.skill.act(self.env, self.target, self.mode)

    def termination(self, obs: Any) -> float:
        return float(self.target is not None and NavigationSkill.reached(self.env, self.target, self.mode))


class Interact(Option):
    """A one-step option: MiniGrid's ``action`` where ``can(env)``; ``β = 1[done(env, cell)]`` for the
    cell faced when it started."""

    def __init__(self, name: str, env: Any, action: int, can: Callable[[Any], bool],
                 done: Callable[[Any, state.Cell], bool]):
        super().__init__(name, time_limit=1)
        self.env, self.action, self.can, self.done = env, int(action), can, done
        self.faced: state.Cell | None = None

    def initiation(self, obs: Any) -> bool:
        return bool(self.can(self.env))

    def reset(self, obs: Any) -> None:
        self.faced = state.front(self.env)

    def policy(self, obs: Any) -> int:
        return self.action

    def termination(self, obs: Any) -> float:
        return float(self.faced is not None and self.done(self.env, self.faced))


def _faced(env: Any, kind: str) -> Any:
    """The object of type ``kind`` the agent faces, or ``None``."""
    obj = state.cell(env, state.front(env))
    return obj if obj is not None and obj.type == kind else None


def _can_open(env: Any) -> bool:
    door = _faced(env, "door")
    if door is None or door.is_open:
        return False
    held = env.unwrapped.carrying
    return not door.is_locked or (held is not None and held.type == "key" and held.color == door.color)


def _beyond_open_door(env: Any) -> state.Cell | None:
    door = _faced(env, "door")
    if door is None or not door.is_open:
        return None
    fx, fy = state.front(env)
    d = DIR_TO_VEC[env.unwrapped.agent_dir]
    beyond = (fx + int(d[0]), fy + int(d[1]))
    u = env.unwrapped
    if not (0 <= beyond[0] < u.grid.width and 0 <= beyond[1] < u.grid.height):
        return None
    return beyond if state.is_passable(state.cell(env, beyond)) else None


def minigrid_options(env: Any, spec: TaskSpec, skill: NavigationSkill, time_limit: int | None = None) -> list[Option]:
    """The options of the module docstring over ``env`` (a MiniGrid env, possibly wrapped), in the order
    of :data:`OPTION_NAMES`; ``time_limit`` of the "go to" options defaults to ``2 (width + height)``."""
    u = env.unwrapped
    if time_limit is None:
        time_limit = 2 * (u.width + u.height)

    def rooms() -> tuple[state.RoomMap, frozenset[int]]:
        rm = state.room_map(env, spec.openings)
        return rm, state.agent_rooms(env, rm)

    def goal(e: Any) -> state.Cell | None:
        rm, a = rooms()
        hit = state.first_in_rooms(e, rm, "goal", a)
        return None if hit is None else hit[0]

    def key(e: Any) -> state.Cell | None:
        if e.unwrapped.carrying is not None:
            return None
        rm, a = rooms()
        hit = state.first_in_rooms(e, rm, "key", a)
        return None if hit is None else hit[0]

    def closed_door(e: Any) -> state.Cell | None:
        rm, a = rooms()
        hit = state.first_in_rooms(e, rm, "door", a, where=lambda d: not d.is_open)
        return None if hit is None else hit[0]

    def open_door(e: Any) -> state.Cell | None:
        rm, a = rooms()
        hit = state.first_in_rooms(e, rm, "door", a, where=lambda d: bool(d.is_open))
        return None if hit is None else hit[0]

    def opening(k: int) -> Resolver:
        def resolve(e: Any) -> state.Cell | None:
            rm, a = rooms()
            if k >= len(rm.openings) or not state.rooms_next_to(rm, rm.openings[k]) & a:
                return None
            return rm.openings[k]
        return resolve

    def carries_key(e: Any, _: state.Cell) -> bool:
        held = e.unwrapped.carrying
        return held is not None and held.type == "key"

    def door_open(e: Any, c: state.Cell) -> bool:
        obj = state.cell(e, c)
        return obj is not None and obj.type == "door" and bool(obj.is_open)

    names = iter(OPTION_NAMES)
    opts: list[Option] = [
        GoTo(next(names), env, skill, "reach", goal, time_limit),
        GoTo(next(names), env, skill, "face", key, time_limit),
        Interact(next(names), env, Actions.pickup,
                 lambda e: e.unwrapped.carrying is None and _faced(e, "key") is not None, carries_key),
        GoTo(next(names), env, skill, "face", closed_door, time_limit),
        Interact(next(names), env, Actions.toggle, _can_open, door_open),
        GoTo(next(names), env, skill, "face", open_door, time_limit),
        GoTo(next(names), env, skill, "reach", _beyond_open_door, time_limit),
    ]
    opts += [GoTo(next(names), env, skill, "reach", opening(k), time_limit) for k in range(N_OPENINGS)]
    others = list(opts)
    opts.append(Option(next(names), policy=lambda obs: int(Actions.left),
                       initiation=lambda obs: not any(o.initiation(obs) for o in others),
                       termination=lambda obs: 1.0, time_limit=1))
    return opts


class HighLevelState:
    """The high level's observation of a MiniGrid env: ``(place, goal room, bits)``.

    * ``place``: the agent's room number when ``spec.room_ids`` (else 0), or ``R + k`` on opening ``k``,
      or ``R + 4`` on a door (``R`` = :data:`~skillworks.tasks.minigrid.state.N_ROOMS_MAX`);
    * ``goal room``: the goal's room number when ``spec.room_ids``, else ``R``;
    * bits: carrying a key, a key in ``A(s)``, a closed door next to ``A(s)``, facing a closed door,
      facing a door it can open, facing an open door, facing a key, the goal in ``A(s)``.

    ``discrete=True`` (for tabular learners): the index
    ``(place · (R + 1) + goal room) · 2⁸ + Σ_j bit_j 2^j`` in ``Discrete((R + 5)(R + 1) 2⁸)``;
    ``discrete=False`` (for neural learners): the one-hot codes of ``place`` and ``goal room`` and the
    bits, concatenated, in ``Box(0, 1, (2R + 14,))``.
    """

    N_BITS = 8

    def __init__(self, env: Any, spec: TaskSpec, discrete: bool = True):
        self.env, self.spec, self.discrete = env, spec, bool(discrete)
        r = state.N_ROOMS_MAX
        self.n_places, self.n_goal_rooms = r + N_OPENINGS + 1, r + 1
        if self.discrete:
            self.observation_space = spaces.Discrete(self.n_places * self.n_goal_rooms * 2 ** self.N_BITS)
        else:
            self.observation_space = spaces.Box(0.0, 1.0, (self.n_places + self.n_goal_rooms + self.N_BITS,),
                                                np.float32)

    def parts(self) -> tuple[int, int, tuple[bool, ...]]:
        """``(place, goal room, bits)`` of the env's current state (class docstring)."""
        e, r = self.env, state.N_ROOMS_MAX
        rm = state.room_map(e, self.spec.openings)
        a = state.agent_rooms(e, rm)
        pos = _pos(e)
        if pos in rm.openings:
            place = r + rm.openings.index(pos)
        elif rm.labels[pos] < 0:
            place = r + N_OPENINGS
        else:
            place = int(rm.labels[pos]) if self.spec.room_ids else 0
        goal_room = r
        goals = state.objects_of(e, "goal")
        if self.spec.room_ids and goals:
            goal_room = max(int(rm.labels[goals[0][0]]), 0)
        held = e.unwrapped.carrying
        door = _faced(e, "door")
        bits = (held is not None and held.type == "key",
                held is None and state.first_in_rooms(e, rm, "key", a) is not None,
                state.first_in_rooms(e, rm, "door", a, where=lambda d: not d.is_open) is not None,
                door is not None and not door.is_open,
                _can_open(e),
                door is not None and bool(door.is_open),
                _faced(e, "key") is not None,
                state.first_in_rooms(e, rm, "goal", a) is not None)
        return place, goal_room, bits

    def __call__(self, obs: Any) -> Any:
        place, goal_room, bits = self.parts()
        if self.discrete:
            code = sum(int(b) << j for j, b in enumerate(bits))
            return (place * self.n_goal_rooms + goal_room) * 2 ** self.N_BITS + code
        x = np.zeros(self.observation_space.shape, np.float32)
        x[place] = 1.0
        x[self.n_places + goal_room] = 1.0
        x[self.n_places + self.n_goal_rooms:] = bits
        return x
