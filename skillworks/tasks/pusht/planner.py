"""The learned parts of PushT: an option model of the pushes, and a high level that plans on it.

**The option model** (an option model in the sense of Sutton, Precup & Singh 1999, learned
from the pushes made).  A push moves the block by a rigid motion that, away from the walls,
does not depend on where the block is: quasi-static pushing is invariant under moving the
block and the agent together.  So the model keeps, per push ``i``, the running mean of the
block's displacement in its own frame before the push::

    δ_i = mean over executions of ( R(θ₀)ᵀ (p₁ − p₀),  wrap(θ₁ − θ₀) )

and predicts the pose after push ``i`` from pose ``(p, θ)`` as ``(p + R(θ) δ_i^{xy}, θ + δ_i^θ)``.
Nothing about contacts, friction or the shape enters the model: it is fitted from the pushes'
outcomes alone.

**The high level** (:class:`PushPlanner`, an :class:`~options.smdp.OptionLearner` over the push
options of :func:`~skillworks.tasks.pusht.options.push_options`) chooses the push whose
predicted two-push continuation gets closest to the goal, with the cost of a pose the mean
distance between the block's vertices there and at the goal::

    c(x) = mean_k ‖T_x v_k − T_goal v_k‖,     i* = argmin_i min( c(x_i), min_j c(x_ij) )

over pushes already tried (``x_i`` the predicted pose after ``i``, ``x_ij`` after ``i`` then ``j``).
A push not yet tried is chosen first while the exploration budget lasts (``explore`` pushes,
uniformly among the untried, then among all): that is how the model gets its data.  Every
execution, exploration and evaluation alike, updates the model.  No copy of the simulator
and no demonstration is used; the vertices are the block's given shape.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from worlds.validation import LIMITS, declare, integer

from options.core.checks import check_natural
from options.core.transition import Transition
from options.smdp import OptionLearner

from .world import BlockShape, block_shape, to_block, to_world

__all__ = ["PushModel", "PushPlanner", "pose_cost"]


def _wrap(a: np.ndarray) -> np.ndarray:
    return (a + np.pi) % (2 * np.pi) - np.pi


def pose_cost(shape: BlockShape, poses: np.ndarray) -> np.ndarray:
    """``c(x)``: mean distance of the block's vertices at poses ``(…, 3)`` from the goal's."""
    k = shape.keypoints
    here = to_world(k, np.asarray(poses)[..., None, :])
    goal = to_world(k, shape.goal)
    return np.linalg.norm(here - goal, axis=-1).mean(axis=-1)


class PushModel:
    """The running mean ``δ_i`` of each push's displacement in the block's frame, and its count ``n_i``."""

    @declare(n_pushes=integer(ge=1, le=LIMITS["table"]))
    def __init__(self, n_pushes: int):
        self.mean = np.zeros((n_pushes, 3))
        self.count = np.zeros(n_pushes, dtype=np.int64)

    @staticmethod
    def displacement(before: np.ndarray, after: np.ndarray) -> np.ndarray:
        """``(R(θ₀)ᵀ (p₁ − p₀), wrap(θ₁ − θ₀))`` of block poses ``before`` and ``after``."""
        return np.append(to_block(after[:2], before), _wrap(after[2] - before[2]))

    def update(self, push: int, before: np.ndarray, after: np.ndarray) -> None:
        self.count[push] += 1
        self.mean[push] += (self.displacement(before, after) - self.mean[push]) / self.count[push]

    def predict(self, poses: np.ndarray, pushes: np.ndarray) -> np.ndarray:
        """Poses ``(…, 3)`` after pushes ``(…)`` (broadcast): ``(p + R(θ) δ^{xy}, θ + δ^θ)``."""
        d = self.mean[pushes]
        th = poses[..., 2]
        c, s = np.cos(th), np.sin(th)
        return np.stack([poses[..., 0] + c * d[..., 0] - s * d[..., 1],
                         poses[..., 1] + s * d[..., 0] + c * d[..., 1], th + d[..., 2]], axis=-1)


class PushPlanner(OptionLearner):
    """Plans on the learned :class:`PushModel` two pushes ahead; explores untried pushes first (module docstring)."""

    kind = "pusht.push_planner"
    version = 1

    def __init__(self, env: Any, shape: BlockShape | None = None, explore: int = 200, seed: int | None = None):
        """``env``: the options env of the pushes; ``shape``: the block's (default: read from ``env``'s world)."""
        self._init_protocol(seed)
        self.env = env
        self.shape = block_shape(env.env) if shape is None else shape
        self.explore = check_natural(explore, "explore")
        self.model = PushModel(len(env.options))
        self.executed = 0

    @property
    def n_options(self) -> int:
        return len(self.model.count)

    def _pose(self, obs: Any) -> np.ndarray:
        return np.asarray(obs, dtype=float)[2:5]

    def plan(self, obs: Any, mask: np.ndarray | None = None) -> int:
        """The push of the two-push lookahead on the model (module docstring), among pushes tried that
        ``mask`` allows (the first allowed push where none is tried)."""
        allowed = np.ones(self.n_options, bool) if mask is None else np.asarray(mask, bool)
        if not allowed.any():
            raise ValueError("the mask allows no push")
        tried = np.flatnonzero((self.model.count > 0) & allowed)
        if len(tried) == 0:
            return int(np.flatnonzero(allowed)[0])
        pose = self._pose(obs)
        one = self.model.predict(pose, tried)                                  # (m, 3)
        two = self.model.predict(one[:, None, :], tried[None, :])             # (m, m, 3)
        best = np.minimum(pose_cost(self.shape, one), pose_cost(self.shape, two).min(axis=1))
        return int(tried[int(np.argmin(best))])

    def act(self, obs: Any, mask: np.ndarray | None = None) -> int:
        allowed = np.ones(self.n_options, bool) if mask is None else np.asarray(mask, bool)
        if self.executed < self.explore:
            untried = np.flatnonzero((self.model.count == 0) & allowed)
            pool = untried if len(untried) else np.flatnonzero(allowed)
            return int(self.rng.choice(pool))
        return self.plan(obs, mask)

    def observe(self, t: Transition, next_mask: np.ndarray, done: bool, trace: list) -> int | None:
        self.model.update(int(t.action), self._pose(t.obs), self._pose(t.next_obs))
        self.executed += 1
        return None if done else self.act(t.next_obs, next_mask)

    def _predict(self, observation: Any, state: Any, deterministic: bool, mask: np.ndarray | None):
        return self.plan(observation, mask), None

    def _get_state(self) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
        return ({"explore": self.explore, "executed": self.executed, "polygons": [p.tolist() for p in self.shape.polygons],
                 "agent_radius": self.shape.agent_radius, "goal": self.shape.goal.tolist()},
                {"mean": self.model.mean, "count": self.model.count})

    @classmethod
    def _from_state(cls, config: dict[str, Any], arrays: dict[str, np.ndarray], env: Any = None) -> PushPlanner:
        shape = BlockShape(tuple(np.asarray(p, dtype=float) for p in config["polygons"]),
                           float(config["agent_radius"]), np.asarray(config["goal"], dtype=float))
        learner = cls.__new__(cls)
        learner._init_protocol(None)
        learner.env, learner.shape, learner.explore = env, shape, int(config["explore"])
        learner.model = PushModel(len(arrays["count"]))
        learner.model.mean, learner.model.count = arrays["mean"], arrays["count"].astype(np.int64)
        learner.executed = int(config["executed"])
        return learner
