"""The pushes of PushT as options, and the SMDP over them.

Each push ``(c, u, d)`` of :func:`~skillworks.tasks.pusht.motion.push_set` becomes one option
(Sutton, Precup & Singh 1999): initiation everywhere (the agent passes through the walls,
so every approach point can be reached), policy :class:`~skillworks.tasks.pusht.motion.PushSkill`
(walk around the block, press, retreat), termination when the push is over.
:func:`push_env` is the :class:`~options.env.OptionsEnv` over them on a PushT world: its
observation stays the env's own state, its reward the env's, and its episode ends on the
env's success rule or its 300-step limit (a push cut there is truncated).
"""

from __future__ import annotations

import gymnasium as gym

from options.env import OptionsEnv
from options.option import Option

from .motion import MotionConfig, Push, PushSkill, push_set
from .world import BlockShape, block_shape, make_world

__all__ = ["push_options", "push_env", "OPTION_TIME_LIMIT"]

OPTION_TIME_LIMIT = 80
"""Most env steps one push may take (walk, press and retreat)."""


def push_options(shape: BlockShape, pushes: list[Push], config: MotionConfig | None = None) -> list[Option]:
    """One option per push: I = everywhere, π = :class:`PushSkill`, β = 1 once the push is over."""
    options = []
    for push in pushes:
        skill = PushSkill(shape, push, config)
        options.append(Option.from_skill(skill, termination=lambda obs, s=skill: float(s.done),
                                         time_limit=OPTION_TIME_LIMIT))
    return options


def push_env(shape: str = "T", pushes: list[Push] | None = None, config: MotionConfig | None = None,
             world: gym.Env | None = None) -> tuple[OptionsEnv, BlockShape, list[Push]]:
    """``(env, block shape, pushes)``: the options env over the pushes on a PushT world of ``shape``."""
    world = make_world(shape) if world is None else world
    block = block_shape(world)
    pushes = push_set(block) if pushes is None else pushes
    return OptionsEnv(world, push_options(block, pushes, config), gamma=1.0), block, pushes
