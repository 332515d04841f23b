"""The kitchen seen by options: predicates over its observation, the per-block options, the SMDP.

:class:`KitchenView` reads a kitchen observation (:class:`worlds.kitchen.KitchenEnv`):
block ``i`` in its target, touching, graspable, held, and with :func:`push_pose_check` at
its push pose.  :func:`kitchen_options` wraps a mode's skills (:mod:`skillworks.tasks.kitchen.skills`, or
any objects with ``for_block(i)``) as per-block options with initiation = "block ``i`` is
not in its target and the agent can reach it" (approach: hands free; grasp: touching it;
carry: holding it; place: holding it inside its target; push: at its push pose) and
termination = the subgoal (touching / holding / block in target / released), contact
lost, or the time limit (:data:`TIME_LIMITS`).  :func:`clear_counter` is an option whose
policy returns these options (options calling options): approach → grasp → carry →
place, block by block.  :class:`BlockStatus` is the high level's abstraction and
:func:`high_level_env` the :class:`~options.env.OptionsEnv` over the options;
:class:`HeldBlock` makes the observation say which block is held (:func:`kitchen_world`
adds it in ``grip`` mode).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any, Protocol
from collections.abc import Callable

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from worlds import physics
from worlds.kitchen import KitchenEnv, obs_layout

from options.env import OptionsEnv
from options.option import Option
from options.regions import predicate

__all__ = ["MODES", "TIME_LIMITS", "TOUCH", "BlockSkill", "KitchenView", "BlockStatus", "HeldBlock",
           "push_pose_check", "kitchen_options", "clear_counter", "kitchen_world", "high_level_env"]

MODES = ("grip", "push")
"""With the gripper (approach, grasp, carry, place) or without it (approach, push)."""
TIME_LIMITS = {"approach": 60, "grasp": 1, "carry": 120, "place": 1, "push": 150}
"""Time limit (primitive steps) of each kind of option."""
TOUCH = 0.04
"""Touching = the agent's centre within ``radius + TOUCH`` of the block (the world grasps within 0.05)."""


class BlockSkill(Protocol):
    """What :func:`kitchen_options` needs of a skill: the same skill working on another block."""

    def for_block(self, block: int) -> Any: ...


class KitchenView:
    """Predicates over a kitchen observation: block in target, touching, holding, at the push pose.

    Built from a :class:`~worlds.kitchen.KitchenEnv` (its layout, target cells,
    block sizes and assignment are static); every method reads only ``obs``.
    """

    def __init__(self, env: KitchenEnv):
        env = env.unwrapped
        self.n_blocks = env.n_blocks
        self.gripper = env.gripper
        self.radius = env.radius
        self.layout = env.layout
        self.half = np.asarray(env.block_sizes) / 2
        self._b0, self._t0 = obs_layout(self.n_blocks, self.gripper)
        self._masks = env.block_target_masks()  # (n, H, W): block i's target cells

    def blocks(self, obs) -> np.ndarray:
        """``(n, 4)``: x, y, cos θ, sin θ per block."""
        return np.asarray(obs[self._b0:self._t0], dtype=float).reshape(self.n_blocks, 4)

    def corner_cells(self, obs) -> tuple[np.ndarray, np.ndarray]:
        """``(rows, cols)``, each ``int[n, 4]``: the cell of every corner of every block, clipped to the map."""
        b = self.blocks(obs)
        corners = physics.box_corners(b[:, 0], b[:, 1], b[:, 2], b[:, 3], self.half, self.half)
        cells = physics.cells_of(self.layout, corners)
        H, W = self.layout.height, self.layout.width
        return np.clip(cells[..., 0], 0, H - 1), np.clip(cells[..., 1], 0, W - 1)

    def done(self, obs) -> np.ndarray:
        """``bool[n]``: every corner of block ``i`` lies in its target's cells."""
        rows, cols = self.corner_cells(obs)
        return self._masks[np.arange(self.n_blocks)[:, None], rows, cols].all(axis=1)

    def distances(self, obs) -> np.ndarray:
        """``float[n]``: distance from the agent's centre to each block's square."""
        b = self.blocks(obs)
        d = np.asarray(obs[0:2], dtype=float) - b[:, :2]
        qx = np.abs(b[:, 2] * d[:, 0] + b[:, 3] * d[:, 1]) - self.half
        qy = np.abs(-b[:, 3] * d[:, 0] + b[:, 2] * d[:, 1]) - self.half
        return np.hypot(np.maximum(qx, 0.0), np.maximum(qy, 0.0))

    def touching(self, obs) -> np.ndarray:
        return self.distances(obs) <= self.radius + TOUCH

    def graspable(self, obs) -> int | None:
        """The block a grasp would take: the nearest one, if touching (``None`` while holding)."""
        if self.held(obs) is not None:
            return None
        d = self.distances(obs)
        i = int(np.argmin(d))
        return i if d[i] <= self.radius + TOUCH else None

    def held(self, obs) -> int | None:
        """The held block (the observation of :class:`HeldBlock`: ``obs[4] = i + 1``), else ``None``."""
        if not self.gripper or obs[4] < 0.5:
            return None
        return int(round(float(obs[4]))) - 1


class BlockStatus:
    """Abstraction ``s = phase·2ⁿ + Σ_i 2^i·done_i`` for the high level.

    ``done_i``: block ``i`` in its target.  ``phase`` says where the agent is:
    ``j`` (``0 ≤ j < n``) hands free, no undone block graspable, ``j`` the nearest
    undone block (0 when all are done); ``n + i`` undone block ``i`` graspable;
    ``2n + i`` holding block ``i`` (gripper) — without the gripper, ``n + i`` at
    block ``i``'s push pose.
    """

    def __init__(self, view: KitchenView, at_pose: Callable[[Any], np.ndarray] | None = None):
        self.view = view
        self.at_pose = at_pose
        n = view.n_blocks
        self.n_phases = (3 if view.gripper else 2) * n
        self.n_states = self.n_phases * 2 ** n
        self.observation_space = spaces.Discrete(self.n_states)
        self._bits = 2 ** np.arange(n)

    def __call__(self, obs) -> int:
        v, n = self.view, self.view.n_blocks
        done = v.done(obs)
        code = int(done @ self._bits)
        if v.gripper:
            h = v.held(obs)
            if h is not None:
                return (2 * n + h) * 2 ** n + code
            g = v.graspable(obs)
            if g is not None and not done[g]:
                return (n + g) * 2 ** n + code
        elif self.at_pose is not None:
            near = np.flatnonzero(self.at_pose(obs) & ~done)
            if near.size:
                return (n + int(near[0])) * 2 ** n + code
        undone = np.flatnonzero(~done)
        j = int(undone[np.argmin(v.distances(obs)[undone])]) if undone.size else 0
        return j * 2 ** n + code


def push_pose_check(view: KitchenView, skills: Mapping[str, BlockSkill],
                    tol: float = 0.2) -> Callable[[Any], np.ndarray]:
    """``obs -> bool[n]``: the agent within ``tol`` of block ``i``'s push pose."""
    approach = skills["approach"]
    gap = approach.params()["gap"]
    per_block = [approach.for_block(i) for i in range(view.n_blocks)]

    def at_pose(obs) -> np.ndarray:
        p = np.asarray(obs[0:2], dtype=float)
        return np.array([np.linalg.norm(s.pose(obs, gap)[0] - p) <= tol for s in per_block])

    return at_pose


def kitchen_options(env: KitchenEnv, skills: Mapping[str, BlockSkill], view: KitchenView | None = None,
                    time_limits: dict[str, int] | None = None) -> list[Option]:
    """Per-block options of the skills (module docstring), ordered block by block in ``skills`` order."""
    view = view or KitchenView(env)
    limits = TIME_LIMITS | (time_limits or {})
    opts: list[Option] = []
    at_pose = None if view.gripper else push_pose_check(view, skills)
    for i in range(view.n_blocks):
        undone = predicate(f"block {i} not in its target", lambda o, i=i: not view.done(o)[i])
        done = predicate(f"block {i} in its target", lambda o, i=i: bool(view.done(o)[i]))
        if view.gripper:
            free = predicate("hands free", lambda o: view.held(o) is None)
            touch = predicate(f"block {i} graspable", lambda o, i=i: view.graspable(o) == i)
            holding = predicate(f"holding block {i}", lambda o, i=i: view.held(o) == i)
            regions = {
                "approach": (undone & free & ~touch, touch),
                "grasp": (undone & free & touch, None),
                "carry": (undone & holding, done | ~holding),
                "place": (done & holding, None),
            }
        else:
            pose = predicate(f"at block {i}'s push pose", lambda o, i=i: bool(at_pose(o)[i]))
            near = predicate(f"pushing block {i}",
                             lambda o, i=i: bool(view.distances(o)[i] <= view.radius + 0.25))
            regions = {"approach": (undone & ~pose, pose), "push": (undone & pose, done | ~near)}
        for kind, (init, term) in regions.items():
            skill = skills[kind].for_block(i)
            opts.append(Option.from_skill(skill, initiation=init, termination=term, time_limit=limits[kind],
                                          name=f"{kind} block {i}"))
    return opts


class _ClearPolicy:
    """Picks the next per-block option: finish the held block, else grasp a touched one, else approach the nearest."""

    def __init__(self, view: KitchenView, options: list[Option]):
        self.view = view
        self.by_name = {o.name: o for o in options}

    def act(self, obs) -> Option:
        v = self.view
        done = v.done(obs)
        if v.gripper:
            h = v.held(obs)
            if h is not None:
                return self.by_name[f"{'place' if done[h] else 'carry'} block {h}"]
            g = v.graspable(obs)
            if g is not None and not done[g]:
                return self.by_name[f"grasp block {g}"]
        undone = np.flatnonzero(~done)
        i = int(undone[np.argmin(v.distances(obs)[undone])])
        for kind in ("push", "approach"):
            o = self.by_name.get(f"{kind} block {i}")
            if o is not None and o.initiation(obs):
                return o
        raise RuntimeError(f"clear the counter: no option of block {i} can start here")


def clear_counter(view: KitchenView, options: list[Option], time_limit: int = 1000) -> Option:
    """An option over options: puts every block in its target and lets go (initiation: not yet so)."""
    cleared = predicate("every block in its target, hands free",
                        lambda o: bool(view.done(o).all()) and view.held(o) is None)
    return Option("clear the counter", _ClearPolicy(view, options), initiation=~cleared, termination=cleared,
                  time_limit=time_limit)


class HeldBlock(gym.ObservationWrapper):
    """The kitchen's held flag ``obs[4]`` replaced by ``i + 1`` while block ``i`` is held (0 when none).

    The world's flag says *that* a block is held, not which; touching two blocks
    makes "the nearest one" ambiguous.  Bounds of that entry become ``[0, n_blocks]``.
    """

    def __init__(self, env: KitchenEnv):
        if not env.unwrapped.gripper:
            raise ValueError("HeldBlock needs a kitchen with gripper=True")
        super().__init__(env)
        low, high = env.observation_space.low.copy(), env.observation_space.high.copy()
        high[4] = env.unwrapped.n_blocks
        self.observation_space = spaces.Box(low, high, dtype=np.float32)

    def observation(self, obs):
        held = self.env.unwrapped.held
        obs = obs.copy()
        obs[4] = 0.0 if held is None else held + 1.0
        return obs


def kitchen_world(mode: str = "grip", n_blocks: int = 3, max_episode_steps: int = 500, **kwargs) -> gym.Env:
    """The kitchen the options run in: sparse reward; in ``grip`` mode with the gripper, wrapped in :class:`HeldBlock`."""
    if mode not in MODES:
        raise ValueError(f"unknown mode {mode!r}; choose from {list(MODES)}")
    env = KitchenEnv(n_blocks=n_blocks, gripper=mode == "grip", max_episode_steps=max_episode_steps, **kwargs)
    return HeldBlock(env) if mode == "grip" else env


def high_level_env(mode: str, skills: Mapping[str, BlockSkill], n_blocks: int = 3, max_episode_steps: int = 500,
                   gamma: float = 0.99, wrap: Callable[[gym.Env], gym.Env] | None = None,
                   **env_kwargs) -> tuple[OptionsEnv, BlockStatus]:
    """The SMDP over the per-block options, observed through :class:`BlockStatus` (``wrap`` wraps the world)."""
    world = kitchen_world(mode, n_blocks, max_episode_steps, **env_kwargs)
    if wrap is not None:
        world = wrap(world)
    view = KitchenView(world)
    opts = kitchen_options(world, skills, view)
    status = BlockStatus(view, None if view.gripper else push_pose_check(view, skills))
    return OptionsEnv(world, opts, gamma=gamma, observation=status), status
