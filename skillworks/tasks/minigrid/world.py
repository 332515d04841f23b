"""The MiniGrid tasks of the room and the world wrapper the options run in.

:data:`TASKS` names each task by a short key (``doorkey_8x8``, ``fourrooms``, ``multiroom_n6``,
``keycorridor_s3r3``) with its Gymnasium id and what its options need to know (whether its rooms are
joined by openings, whether the high level tells rooms apart).  :func:`make_world` builds the env
as :func:`gymnasium.make` does, wrapped in :class:`MiniGridWorld`, which adds
``info["is_success"] = terminated ∧ reward > 0`` — MiniGrid's own success signal: its reward is
``1 − 0.9 · step_count / max_steps`` on reaching the goal (or the mission's object) and 0 otherwise.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import minigrid  # noqa: F401  (registers the MiniGrid-* ids)

__all__ = ["TaskSpec", "TASKS", "MiniGridWorld", "make_world", "task"]


@dataclass(frozen=True)
class TaskSpec:
    """One MiniGrid task.

    Attributes:
        key: the short name used in figures and flags.
        env_id: the Gymnasium id.
        openings: rooms are joined by wall openings (passages without doors), as in the four rooms.
        room_ids: the high level's state names the agent's and the goal's rooms (a fixed wall plan).
    """

    key: str
    env_id: str
    openings: bool = False
    room_ids: bool = False


TASKS: dict[str, TaskSpec] = {t.key: t for t in (
    TaskSpec("fourrooms", "MiniGrid-FourRooms-v0", openings=True, room_ids=True),
    TaskSpec("doorkey_8x8", "MiniGrid-DoorKey-8x8-v0"),
    TaskSpec("multiroom_n6", "MiniGrid-MultiRoom-N6-v0"),
    TaskSpec("keycorridor_s3r3", "MiniGrid-KeyCorridorS3R3-v0"),
)}


def task(key: str) -> TaskSpec:
    """The :class:`TaskSpec` named ``key``; a ``ValueError`` listing the known ones otherwise."""
    if key not in TASKS:
        raise ValueError(f"task must be one of {sorted(TASKS)}, got {key!r}")
    return TASKS[key]


class MiniGridWorld(gym.Wrapper):
    """A MiniGrid env whose ``info`` says ``is_success`` (module docstring); observations pass unchanged."""

    def step(self, action: Any):
        obs, reward, terminated, truncated, info = self.env.step(action)
        info = dict(info)
        info["is_success"] = bool(terminated and reward > 0)
        return obs, reward, terminated, truncated, info


def make_world(key: str, **kwargs: Any) -> MiniGridWorld:
    """``MiniGridWorld(gymnasium.make(TASKS[key].env_id, **kwargs))``."""
    return MiniGridWorld(gym.make(task(key).env_id, **kwargs))
