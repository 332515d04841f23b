"""PushT (``gym_pusht/PushT-v0``, the task of Diffusion Policy and LeRobot) as a world for options.

:func:`make_world` builds the env with ``obs_type="state"`` and keeps all of it: the action
(the agent's target position in pixels, ``Box(0, 512, (2,))``, PD-controlled at 10 Hz: ten
0.01 s substeps of ``a = k_p (target − p) − k_v v`` with ``k_p = 100, k_v = 20``), the reward
(``clip(coverage / 0.95, 0, 1)``), the success rule (``coverage > 0.95`` terminates) and the
300-step time limit.  The observation is the env's ``[agent x, agent y, block x, block y,
block θ]``; ``(x, y)`` of the block is its body origin, and a point ``v`` of the block's
frame is at ``(x, y) + R(θ) v`` in the world.

:class:`BlockShape` is what the options are given about the block, as data: its polygons
in the block's frame (read from the env's own shapes), the agent's radius and the goal
pose.  :func:`coverage` recomputes the env's coverage from a pose (the area of the block
inside the goal-placed block, over the block's area), so a planner can score poses it has
not visited.

``shape="L"`` builds the class of :func:`l_block_env`, the same env with an L-shaped block of the same
area scale: nothing of the options or the learned parts is specific to the T.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import gymnasium as gym
import numpy as np

from options.core.checks import check_count

__all__ = ["SHAPES", "BlockShape", "l_block_env", "make_world", "block_shape", "coverage", "to_world", "to_block", "SUCCESS"]

SUCCESS = 0.95
"""The env's success rule: coverage above this."""
SHAPES = ("T", "L")
"""The block shapes :func:`make_world` builds: the env's T, and an L (:func:`l_block_env`)."""


def _pusht():
    try:
        import gym_pusht  # noqa: F401  (registers gym_pusht/PushT-v0)
        from gym_pusht.envs.pusht import PushTEnv
    except ImportError as e:
        raise ImportError("PushT needs gym-pusht: pip install 'skillworks[pusht]'") from e
    return PushTEnv


@lru_cache(maxsize=1)
def l_block_env() -> type:
    """The class ``PushLEnv``: PushT with an L-shaped block (built on first use: gym-pusht is optional)."""
    import pymunk

    PushTEnv = _pusht()

    class PushLEnv(PushTEnv):
        """PushT with an L-shaped block: a 120×30 bar and a 30×90 leg at its left end (the T's two parts)."""

        @staticmethod
        def add_tee(space, position, angle, scale=30, color="LightSlateGray", mask=None):
            if mask is None:
                mask = pymunk.ShapeFilter.ALL_MASKS()
            length = 4
            bar = [(-length * scale / 2, scale), (length * scale / 2, scale), (length * scale / 2, 0),
                   (-length * scale / 2, 0)]
            leg = [(-length * scale / 2, scale), (-length * scale / 2, length * scale),
                   (-length * scale / 2 + scale, length * scale), (-length * scale / 2 + scale, scale)]
            body = pymunk.Body(1, 2 * pymunk.moment_for_poly(1, vertices=bar))
            shapes = [pymunk.Poly(body, bar), pymunk.Poly(body, leg)]
            for shape in shapes:
                shape.filter = pymunk.ShapeFilter(mask=mask)
            body.center_of_gravity = (shapes[0].center_of_gravity + shapes[1].center_of_gravity) / 2
            body.angle = angle
            body.position = position
            body.friction = 1
            space.add(body, *shapes)
            return body, shapes

    return PushLEnv


def make_world(shape: str = "T", max_episode_steps: int = 300) -> gym.Env:
    """The PushT env (``obs_type="state"``) with its ``shape`` block, under a ``max_episode_steps`` time limit."""
    if shape not in SHAPES:
        raise ValueError(f"shape must be one of {SHAPES}, got {shape!r}")
    check_count(max_episode_steps, "max_episode_steps", optional=False)
    cls = _pusht() if shape == "T" else l_block_env()
    return gym.wrappers.TimeLimit(cls(obs_type="state"), max_episode_steps)


@dataclass(frozen=True)
class BlockShape:
    """What the options are given about the block: its polygons (block frame), the agent's radius, the goal."""

    polygons: tuple[np.ndarray, ...]
    """Each ``(n, 2)``, counter-clockwise or not, in the block's frame (pixels)."""
    agent_radius: float
    goal: np.ndarray
    """The goal pose ``(x, y, θ)`` of the block's frame."""

    @property
    def area(self) -> float:
        return float(sum(_shoelace(p) for p in self.polygons))

    @property
    def keypoints(self) -> np.ndarray:
        """Every polygon vertex, ``(m, 2)`` in the block's frame."""
        return np.concatenate(self.polygons)


def _shoelace(p: np.ndarray) -> float:
    x, y = p[:, 0], p[:, 1]
    return 0.5 * abs(float(x @ np.roll(y, -1) - y @ np.roll(x, -1)))


def block_shape(env: gym.Env) -> BlockShape:
    """The block's polygons, the agent's radius and the goal pose, read from a PushT env's own shapes."""
    u = env.unwrapped
    if getattr(u, "block", None) is None:
        env.reset(seed=0)
    polygons = tuple(np.array([tuple(v) for v in s.get_vertices()], dtype=float) for s in u.block.shapes)
    (agent,) = u.agent.shapes
    return BlockShape(polygons, float(agent.radius), np.asarray(u.goal_pose, dtype=float))


def to_world(points: np.ndarray, pose: np.ndarray) -> np.ndarray:
    """Block-frame ``points (…, 2)`` at ``pose = (x, y, θ)`` (or poses ``(…, 3)``): ``(x, y) + R(θ) v``."""
    pose = np.asarray(pose, dtype=float)
    c, s = np.cos(pose[..., 2]), np.sin(pose[..., 2])
    px, py = points[..., 0], points[..., 1]
    return np.stack([pose[..., 0] + c * px - s * py, pose[..., 1] + s * px + c * py], axis=-1)


def to_block(points: np.ndarray, pose: np.ndarray) -> np.ndarray:
    """World ``points (…, 2)`` in the frame of a block at ``pose = (x, y, θ)``: ``R(θ)ᵀ (p − (x, y))``, the inverse
    of :func:`to_world`."""
    pose = np.asarray(pose, dtype=float)
    c, s = np.cos(pose[..., 2]), np.sin(pose[..., 2])
    dx, dy = points[..., 0] - pose[..., 0], points[..., 1] - pose[..., 1]
    return np.stack([c * dx + s * dy, -s * dx + c * dy], axis=-1)


def coverage(shape: BlockShape, pose: np.ndarray) -> float:
    """The env's coverage at block ``pose``: area(block ∩ goal-placed block) / area(goal-placed block)."""
    from shapely.geometry import Polygon
    from shapely.ops import unary_union

    block = unary_union([Polygon(to_world(p, pose)) for p in shape.polygons])
    goal = unary_union([Polygon(to_world(p, shape.goal)) for p in shape.polygons])
    return float(goal.intersection(block).area / goal.area)
