"""The kitchen tasks of :mod:`worlds.kitchen_tasks` seen by options: targets read from the observation, the SMDP.

The per-block options (Sutton, Precup & Singh 1999, "Between MDPs and semi-MDPs: a
framework for temporal abstraction in reinforcement learning") of
:func:`options.kitchen.kitchen_options` apply unchanged:
their skills read each dish's target centre from the observation, and their
initiation and termination sets read "dish ``i`` in its target" from
:class:`TaskView`, which decodes this episode's target region of every dish from
that centre (the kitchen's :class:`~options.kitchen.KitchenView` fixes the
targets at construction).  The initiation sets stay those of the kitchen — an
option is allowed wherever it can run — so the rules of the task (stacking,
blocking, nesting) are left for the high level to discover.
:func:`order_high_level_env` is the :class:`~options.env.OptionsEnv` over these
options observed through :class:`PlacedStatus` (which dishes are in their targets
× what the hands hold or touch); :func:`rank_policy` the option choice that puts
the dishes away largest first, an upper reference for a learned high level.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any, Callable

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from worlds import geometry
from worlds.kitchen import obs_layout
from worlds.kitchen_tasks import REGIONS, KitchenOrderEnv

from .env import OptionsEnv
from .kitchen import BlockSkill, BlockStatus, HeldBlock, KitchenView, kitchen_options
from .option import Option

__all__ = ["TaskView", "PlacedStatus", "order_world", "order_options", "order_high_level_env", "rank_policy"]


class TaskView(KitchenView):
    """:class:`~options.kitchen.KitchenView` whose "in its target" reads each dish's target from the observation.

    Dish ``i``'s target region is the region whose centre is nearest to the target
    centre ``t_i`` the observation carries; "in its target" = all four corners of
    the dish in that region's cells (the world's own test).
    """

    def __init__(self, env: KitchenOrderEnv):
        super().__init__(env)
        world = env.unwrapped
        H, W = self.layout.height, self.layout.width
        self.region_masks = np.zeros((len(REGIONS), H, W), dtype=bool)
        centres = []
        for k, name in enumerate(REGIONS):
            cells = world.target_cells[name]
            for r, c in cells:
                self.region_masks[k, r, c] = True
            centres.append(np.mean([geometry.cell_center(self.layout, c) for c in cells], axis=0))
        self.region_centres = np.asarray(centres)
        self._target_start = obs_layout(self.n_blocks, self.gripper)[1]

    def regions(self, obs) -> np.ndarray:
        """``int[n]``: index in :data:`~worlds.kitchen_tasks.REGIONS` of each dish's target this episode."""
        t0 = self._target_start
        t = np.asarray(obs[t0:t0 + 2 * self.n_blocks], dtype=float).reshape(self.n_blocks, 1, 2)
        return np.argmin(np.linalg.norm(t - self.region_centres[None], axis=2), axis=1)

    def done(self, obs) -> np.ndarray:
        """``bool[n]``: every corner of dish ``i`` lies in its target region's cells."""
        rows, cols = self.corner_cells(obs)
        return self.region_masks[self.regions(obs)[:, None], rows, cols].all(axis=1)


class PlacedStatus:
    """Abstraction ``s = phase·2ⁿ + Σ_i 2^i·done_i``: which dishes are in their targets, and the hands.

    ``phase`` is 0 with the hands free and no unplaced dish graspable, ``1 + i`` while
    unplaced dish ``i`` is graspable, ``1 + n + i`` while holding dish ``i`` — so
    ``(2n + 1)·2ⁿ`` states.  Unlike :class:`~options.kitchen.BlockStatus` it does not
    say which dish is nearest: the rules of the task depend on which dishes are put
    away, not on where the agent stands.
    """

    def __init__(self, view: TaskView):
        if not view.gripper:
            raise ValueError("PlacedStatus needs a kitchen with gripper=True")
        self.view = view
        n = view.n_blocks
        self.n_states = (2 * n + 1) * 2 ** n
        self.observation_space = spaces.Discrete(self.n_states)
        self._bits = 2 ** np.arange(n)

    def __call__(self, obs) -> int:
        v, n = self.view, self.view.n_blocks
        done = v.done(obs)
        code = int(done @ self._bits)
        h = v.held(obs)
        if h is not None:
            return (1 + n + h) * 2 ** n + code
        g = v.graspable(obs)
        if g is not None and not done[g]:
            return (1 + g) * 2 ** n + code
        return code


def order_world(n_dishes: int = 4, difficulty: int = 1, task_seed: int = 0, gripper: bool = True,
                **kwargs: Any) -> KitchenOrderEnv | HeldBlock:
    """The task's world for the options: with the gripper wrapped in :class:`~options.kitchen.HeldBlock`."""
    env = KitchenOrderEnv(n_dishes, difficulty, task_seed, gripper=gripper, **kwargs)
    return HeldBlock(env) if gripper else env


def order_options(world: gym.Env, skills: Mapping[str, BlockSkill], view: TaskView | None = None) -> list[Option]:
    """The kitchen's per-block options (:func:`options.kitchen.kitchen_options`) on a :class:`TaskView`."""
    return kitchen_options(world, skills, view or TaskView(world))


def order_high_level_env(skills: Mapping[str, BlockSkill], n_dishes: int = 4, difficulty: int = 1,
                         task_seed: int = 0, gamma: float = 0.99, status: str = "placed",
                         **kwargs: Any) -> tuple[OptionsEnv, PlacedStatus | BlockStatus]:
    """The SMDP over the per-block options of the task (gripper), observed through :class:`PlacedStatus`
    (``status="placed"``) or the kitchen's :class:`~options.kitchen.BlockStatus` (``status="block"``)."""
    if status not in ("placed", "block"):
        raise ValueError(f"status must be 'placed' or 'block', got {status!r}")
    world = order_world(n_dishes, difficulty, task_seed, **kwargs)
    view = TaskView(world)
    abstraction = PlacedStatus(view) if status == "placed" else BlockStatus(view)
    return OptionsEnv(world, order_options(world, skills, view), gamma=gamma, observation=abstraction), abstraction


def rank_policy(env: OptionsEnv, rank: tuple[int, ...]) -> Callable[[Any, np.ndarray], int]:
    """``choose(obs, mask)`` for :func:`options.smdp.run_decisions`: the allowed option of the largest unplaced dish.

    Only the mask is read: a placed dish has no allowed option, so the first dish (largest
    first) with an allowed option is the largest unplaced one; its place, carry, grasp or
    approach, in that order of preference.
    """
    names = env.option_names
    order = sorted(range(len(rank)), key=rank.__getitem__)

    def choose(obs: Any, mask: np.ndarray) -> int:
        allowed = [names[i] for i in np.flatnonzero(mask)]
        for dish in order:
            for kind in ("place", "carry", "grasp", "approach"):
                name = f"{kind} block {dish}"
                if name in allowed:
                    return names.index(name)
        raise ValueError("no option of any dish may start here")

    return choose
