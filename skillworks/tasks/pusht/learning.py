"""PushT learned from interaction: the push model and the planner trained, then measured on held-out episodes.

:func:`learn_and_evaluate` builds the push options on a PushT world (:func:`~.options.push_env`),
lets :class:`~.planner.PushPlanner` learn for ``learn_steps`` env steps (its first ``explore``
pushes tried in turn, the rest planned on the model, every push updating it), then runs
the greedy planner on ``eval_episodes`` fresh episodes whose reset seeds
``EVAL_SEED + i`` are disjoint from training (training resets are seeded once, by the
seed, and then draw from the env's own generator, as the env does).  Success is the env's
own rule (coverage > 0.95) within its 300-step limit.  Every env step of learning counts
in ``env_steps``; evaluation steps are not counted.

What is given and what is learned (the figures' labels say the same):

========================  ========================================================
contact geometry          given: the block's polygons; contacts spaced on the outline
walk around the block     given: a written controller (visibility path, PD target)
press along a direction   given: a written controller
push model                learned from the pushes made (mean displacement per push)
choice of push and depth  learned: planning two pushes ahead on the learned model
========================  ========================================================
"""

from __future__ import annotations

import time
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from worlds.validation import declare_fields

from options.core.checks import check_count, check_natural
from options.smdp import run_decisions

from .options import push_env
from .planner import PushPlanner
from .world import SHAPES, coverage

__all__ = ["PushTConfig", "EVAL_SEED", "learn_and_evaluate", "GIVEN_AND_LEARNED"]

EVAL_SEED = 1_000_000
"""Held-out episode ``i`` resets with seed ``EVAL_SEED + i``; training seeds are far below it."""

GIVEN_AND_LEARNED = {"contact geometry": "given (polygons)", "walk around the block": "given (written controller)",
                     "press": "given (written controller)", "push model": "learned (from pushes)",
                     "choice of push and depth": "learned (planning on the learned model)"}
"""Each part of the PushT agent and whether it was learned or given."""


@declare_fields()
@dataclass(frozen=True)
class PushTConfig:
    """One training run: the block, the learning budget in env steps, the held-out evaluation."""

    shape: str = "T"
    learn_steps: int = 30_000
    """Env steps of learning (exploration included)."""
    explore: int = 400
    """Pushes chosen to try untried pushes before planning."""
    eval_episodes: int = 500
    seed: int = 0

    def __post_init__(self) -> None:
        if self.shape not in SHAPES:
            raise ValueError(f"shape must be one of {SHAPES}, got {self.shape!r}")
        for name in ("learn_steps", "eval_episodes"):
            check_count(getattr(self, name), f"PushTConfig.{name}", optional=False)
        for name in ("explore", "seed"):
            check_natural(getattr(self, name), f"PushTConfig.{name}")
        if self.seed >= EVAL_SEED:
            raise ValueError(f"PushTConfig.seed must be below {EVAL_SEED} (the held-out reset seeds), got {self.seed}")


def learn_and_evaluate(config: PushTConfig, progress: Any = None) -> dict[str, Any]:
    """Train on ``config`` and measure held-out success; ``progress(n)`` is told of each held-out episode.

    Returns the config, ``env_steps`` (all learning interaction), ``success`` (fraction of held-out
    episodes), ``mean_steps`` (their mean length), ``mean_max_coverage`` (mean over episodes of the
    largest coverage reached), the training episodes and the wall seconds of each phase.
    """
    env, shape, pushes = push_env(config.shape)
    learner = PushPlanner(env, shape, explore=config.explore, seed=config.seed)
    t0 = time.perf_counter()
    learner.learn(env, total_steps=config.learn_steps)
    learn_s = time.perf_counter() - t0
    successes, lengths, coverages = [], [], []
    t0 = time.perf_counter()

    def choose(obs: Any, mask: np.ndarray) -> int:
        return int(learner.predict(obs, deterministic=True, action_masks=mask)[0])

    for i in range(config.eval_episodes):
        best = [0.0]

        def observe(t, next_mask, done, trace, best=best):
            best[0] = max([best[0]] + [coverage(shape, np.asarray(step.next_obs)[2:5]) for step in trace])
            return None if done else choose(t.next_obs, next_mask)

        stats = run_decisions(env, choose, observe, seed=EVAL_SEED + i)
        successes.append(bool(stats["success"]))
        lengths.append(int(stats["steps"]))
        coverages.append(best[0])
        if progress is not None:
            progress(1)
    env.close()
    return {"config": asdict(config), "env_steps": learner.num_timesteps, "success": float(np.mean(successes)),
            "mean_steps": float(np.mean(lengths)), "mean_max_coverage": float(np.mean(coverages)),
            "train_episodes": learner.num_episodes, "pushes": len(pushes), "learn_s": learn_s,
            "eval_s": time.perf_counter() - t0}
