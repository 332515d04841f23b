"""Kitchen tasks whose order matters (:mod:`worlds.kitchen_tasks`): random option choice vs a learned high level.

For each task of :data:`TASKS` (``n_dishes``, ``difficulty``, ``task_seed``) over the
shipped kitchen skills as options (:func:`skillworks.tasks.kitchen.order.order_high_level_env`):

* **random**: a uniformly random choice among the options the initiation masks allow,
  at every decision, on ``eval_episodes`` seeded episodes;
* **learned**: SMDP Q-learning (Bradtke & Duff 1995, "Reinforcement learning methods for
  continuous-time Markov decision problems"; :class:`options.learners.QLearning`, ε-greedy) on the
  placed-dishes abstraction (:class:`skillworks.tasks.kitchen.order.PlacedStatus`) for ``episodes`` high-level episodes,
  evaluated greedily (random ties) every ``eval_every`` episodes on ``checkpoint_episodes`` episodes and at
  the end on the same ``eval_episodes`` seeded episodes as the random choice.

Success = the world's ``info["is_success"]`` (``episode_stats["success"]``): every dish put
away with no rule broken (a broken rule also ends the episode, with ``is_success`` false).  The rank order — largest
dish first — is the reference every rule allows (``rank``).  Prints one JSON line per
task for ``kitchen_family_random_success`` and ``kitchen_family_learned_success``
(peer: random), and ``episodes_to_0.9`` (the first checkpoint at ≥ 0.9, or ``None``).
"""

from __future__ import annotations

import argparse
import os
import time
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from benchmarks._report import emit
from skillworks.tasks.kitchen.order import order_high_level_env, order_world, rank_policy
from options.learners import QLearning
from options.smdp import run_decisions
from skillworks.tasks.kitchen.skills import load_skills
from skillworks.processes import pool_map

ROOT = Path(__file__).resolve().parent.parent

TASKS = ((3, 2, 0), (4, 2, 1), (5, 1, 2))
"""(n_dishes, difficulty, task_seed) of the measured tasks."""
EVAL_SEED = 10 ** 6
"""First seed of the evaluation episodes (learning resets draw the learner's own seeds)."""


@dataclass(frozen=True)
class FamilyConfig:
    """Settings of one task's run (defaults: the figures' settings)."""

    task: tuple[int, int, int] = TASKS[0]
    """(n_dishes, difficulty, task_seed)."""
    episodes: int = 250
    """High-level learning episodes."""
    eval_every: int = 25
    """Learning episodes between checkpoints."""
    checkpoint_episodes: int = 20
    """Greedy episodes per checkpoint (seeds from ``2·EVAL_SEED``)."""
    eval_episodes: int = 100
    """Seeded episodes of the random choice, the rank order and the final greedy policy."""
    seed: int = 0
    """Seed of the learner and of the random choice."""
    alpha: float = 0.5
    epsilon: float = 0.1
    initial: float = 0.2
    """Initial Q values: optimistic (above the discounted worth ``γ^k`` of a success ``k ≳ 150`` steps away),
    so untried options get tried, yet low enough that a few failures rule an option out."""
    gamma: float = 0.99


def _env(cfg: FamilyConfig):
    n, d, task_seed = cfg.task
    skills = load_skills("grip", order_world(n, d, task_seed))
    return order_high_level_env(skills, n, d, task_seed, gamma=cfg.gamma, status="placed")


def success_rate(env, choose, episodes: int, seed: int = EVAL_SEED) -> float:
    """Fraction of ``episodes`` seeded episodes (``seed``, ``seed + 1``, ...) the world counts a success."""
    return float(np.mean([run_decisions(env, choose, seed=seed + k)["success"] for k in range(episodes)]))


def run_task(cfg: FamilyConfig) -> dict:
    """Random choice, rank order and SMDP Q-learning on one task (module docstring)."""
    t0 = time.time()
    env, status = _env(cfg)
    eval_env, _ = _env(cfg)
    rng = np.random.default_rng(cfg.seed)
    random = success_rate(eval_env, lambda obs, mask: int(rng.choice(np.flatnonzero(mask))), cfg.eval_episodes)
    rank = success_rate(eval_env, rank_policy(eval_env, eval_env.env.unwrapped.task.rank), cfg.eval_episodes)
    learner = QLearning(status.n_states, len(env.options), alpha=cfg.alpha, epsilon=cfg.epsilon,
                        initial=cfg.initial, seed=cfg.seed)
    curve, to_09, done = [], None, 0
    while done < cfg.episodes:
        learner.learn(env, total_episodes=cfg.eval_every)
        done += cfg.eval_every
        rate = success_rate(eval_env, learner.greedy, cfg.checkpoint_episodes, seed=2 * EVAL_SEED)
        curve.append((done, rate))
        if to_09 is None and rate >= 0.9:
            to_09 = done
    learned = success_rate(eval_env, learner.greedy, cfg.eval_episodes)
    steps = int(sum(r["steps"] for r in learner.episode_stats))
    n, d, task_seed = cfg.task
    out = {"task": cfg.task, "random": random, "rank": rank, "learned": learned, "curve": curve, "to_0.9": to_09,
           "learn_steps": steps, "seconds": time.time() - t0}
    print(f"  KitchenOrder n_dishes={n} difficulty={d} task_seed={task_seed}: random {random:.2f}, rank order "
          f"{rank:.2f}, learned {learned:.2f} after {done} episodes ({steps} primitive steps); checkpoints "
          f"{[(e, round(r, 2)) for e, r in curve]}; {out['seconds']:.0f} s", flush=True)
    return out


def figures(cfg: FamilyConfig = FamilyConfig(), workers: int = min(2, os.cpu_count() or 1)) -> None:
    """Run every task of :data:`TASKS` with ``cfg``'s settings and print the figure lines."""
    jobs = [replace(cfg, task=task) for task in TASKS]
    results = pool_map(run_task, jobs, workers)  # workers end with this process
    for r in results:
        n, d, s = r["task"]
        name = f"worlds/KitchenOrder-v0(n_dishes={n}, difficulty={d}, task_seed={s})"
        emit("kitchen_family_random_success", r["random"],
             f"fraction of {cfg.eval_episodes} seeded episodes cleared by a random choice among the allowed "
             f"options, {name}", task=name, rank_order_success=r["rank"])
        ratio = None if r["random"] == 0 else r["learned"] / r["random"]
        emit("kitchen_family_learned_success", r["learned"],
             f"fraction of the same {cfg.eval_episodes} episodes cleared by greedy SMDP Q-learning after "
             f"{cfg.episodes} high-level episodes ({r['learn_steps']} primitive steps), {name}",
             peer="random choice among the allowed options", peer_value=r["random"], ratio=ratio, task=name,
             episodes_to_0_9=r["to_0.9"], rank_order_success=r["rank"], curve=r["curve"],
             seconds=round(r["seconds"], 1))


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--episodes", type=int, default=FamilyConfig.episodes)
    p.add_argument("--eval-episodes", type=int, default=FamilyConfig.eval_episodes)
    p.add_argument("--seed", type=int, default=FamilyConfig.seed)
    p.add_argument("--workers", type=int, default=min(2, os.cpu_count() or 1), help="processes for the tasks")
    a = p.parse_args(argv)
    figures(FamilyConfig(episodes=a.episodes, eval_episodes=a.eval_episodes, seed=a.seed), a.workers)


if __name__ == "__main__":
    main()
