"""Skill transfer across the kitchen family: skills trained once, new tasks learned at the high level only.

The skills are the shipped kitchen skills (:mod:`skillworks.tasks.kitchen.skills`, gains tuned by ES on
the 3-block kitchen, :func:`skillworks.tasks.kitchen.experiment.training_info` records the
``skill_steps`` primitive steps that cost).  Their gains are read from disk once
(:class:`SkillLibrary`) and bound to each task's world.  The tasks,
:data:`~worlds.kitchen_tasks.HARD_TASKS` by default, are tasks of the family
:mod:`worlds.kitchen_tasks` none of the skills saw: more dishes, their own ranks
(``task_seed``), new targets and dish cells every episode.  Per task and seed:

* **random**: a uniform choice among the options the initiation masks allow, at every decision;
* **transfer** (ours): :class:`skillworks.tasks.kitchen.rank_posterior.RankPosterior` on the
  :class:`~skillworks.tasks.kitchen.order.OrderStatus` abstraction over the transferred skills for
  ``episodes`` high-level episodes.  After every episode (a checkpoint) its greedy success is
  computed exactly in the rule model, over all target draws
  (:func:`greedy_order_success`); *episodes to 0.9* is the first checkpoint
  after which that success stays ≥ ``threshold`` to the end of the budget (``None`` if none).
  The greedy policy at the end is then run in the world on ``heldout_episodes`` held-out
  episodes (seeds from :data:`HELDOUT_SEED`): that is the held-out success.
* **scratch hierarchy** (peer): the same pipeline with the skills trained again for the task,
  counted as the recorded ``skill_steps`` (the seeded ES on the 3-block kitchen) plus the same
  high-level learning from scratch — so in high-level episodes the two are equal, and in
  primitive steps the scratch pipeline pays ``skill_steps`` more per task.
* **flat** PPO and SAC (:func:`skillworks.baselines.flat_success`, stable-baselines3) on the
  primitive actions of the task's world with dense shaping (``reward="dense"``), at
  ``flat_factor ×`` the hierarchy pipeline's primitive steps (skill training plus the whole
  high-level budget, median over seeds) when ``full``, else at the reduced ``flat_steps``.

:func:`run` returns every run; ``benchmarks/bench_transfer.py`` prints the figures.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from skillworks.tasks.kitchen.rank_posterior import RankPosterior
from skillworks.tasks.kitchen.order import order_high_level_env, order_world
from options.smdp import run_decisions
from skillworks.tasks.kitchen.skills import SKILL_SETS, load_skills, make_skill
from skillworks.baselines import flat_success, matched_budget
from skillworks.tasks.kitchen.experiment import training_info
from skillworks.processes import pool_map
from worlds.kitchen_tasks import DISHES, HARD_TASKS, KitchenOrderEnv, KitchenTask, make_task, target_draws

__all__ = ["HELDOUT_SEED", "TransferConfig", "SkillLibrary", "greedy_order_success", "random_success",
           "transfer_run", "flat_run", "run", "smoke_config"]

HELDOUT_SEED = 7 * 10 ** 6
"""First reset seed of the held-out episodes (task ``k`` uses ``HELDOUT_SEED + 10⁴·k + i``)."""


@dataclass(frozen=True)
class TransferConfig:
    """Settings of the transfer experiment (defaults: the default run of ``bench_transfer``)."""

    tasks: tuple[tuple[int, int, int], ...] = HARD_TASKS
    """``(n_dishes, difficulty, task_seed)`` of the new tasks."""
    seeds: int = 10
    """Learner seeds per task."""
    episodes: int = 16
    """High-level learning episodes per run (the budget)."""
    heldout_episodes: int = 12
    """Held-out world episodes of the final greedy policy per run."""
    random_episodes: int = 40
    """World episodes of the random choice per task."""
    threshold: float = 0.9
    noise: float = 0.05
    """The learner's ε: the probability it gives an outcome its hypothesis did not predict."""
    flat_tasks: int = 1
    """The flat learners run on the first ``flat_tasks`` tasks."""
    flat_seeds: int = 1
    flat_steps: dict[str, int] = field(default_factory=lambda: {"ppo": 20_000, "sac": 2_000})
    """Reduced flat budgets (primitive steps) of the default run."""
    flat_factor: int = 10
    full: bool = False
    """Flat learners at ``flat_factor ×`` the hierarchy pipeline's steps instead of ``flat_steps``."""
    flat_eval_episodes: int = 20
    workers: int = 2

    def __post_init__(self) -> None:
        for name in ("seeds", "episodes", "heldout_episodes", "random_episodes", "flat_seeds", "flat_factor",
                     "flat_eval_episodes", "workers"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise ValueError(f"{name} must be a positive integer, got {v!r}")
        if not self.tasks:
            raise ValueError("tasks must name at least one (n_dishes, difficulty, task_seed)")
        for task in self.tasks:
            if len(task) != 3:
                raise ValueError(f"tasks must hold (n_dishes, difficulty, task_seed) triples, got {task!r}")
            make_task(*task)
        if not 0.0 < self.threshold <= 1.0:
            raise ValueError(f"threshold must lie in (0, 1], got {self.threshold!r}")
        if isinstance(self.flat_tasks, bool) or not isinstance(self.flat_tasks, int) or \
                not 0 <= self.flat_tasks <= len(self.tasks):
            raise ValueError(f"flat_tasks must be an integer in [0, {len(self.tasks)}], got {self.flat_tasks!r}")
        for algo, steps in self.flat_steps.items():
            if isinstance(steps, bool) or not isinstance(steps, int) or steps < 1:
                raise ValueError(f"flat_steps[{algo!r}] must be a positive integer, got {steps!r}")


class SkillLibrary:
    """The shipped ``grip`` skills' gains, read from disk once, bound to any kitchen task's world.

    ``loads`` counts the reads (1 after construction); :meth:`skills` builds the skills of a
    world from the gains in memory (:func:`skillworks.tasks.kitchen.skills.make_skill`).
    """

    def __init__(self, directory: Any = None):
        base = load_skills("grip", order_world(DISHES[0], 0, 0), directory)
        self.params = {kind: s.get_params() for kind, s in base.items()}
        self.skill_steps = int(training_info("grip", directory).get("skill_steps", 0))
        self.loads = 1

    def skills(self, world: Any) -> dict[str, Any]:
        """The skills for ``world`` (a :mod:`worlds.kitchen_tasks` world) with the loaded gains."""
        return {kind: make_skill("grip", kind, world, 0, self.params[kind] if len(self.params[kind]) else None)
                for kind in SKILL_SETS["grip"]}


def greedy_order_success(learner: RankPosterior, task: KitchenTask) -> float:
    """Exact probability, over the target draws (:func:`~worlds.kitchen_tasks.target_draws`), that the
    dishes :meth:`RankPosterior.best_dish` puts away one by one from none (no dish graspable) obey the
    rules of ``task`` (the doorway clear once the largest dish is away): the learner's greedy success in
    the rule model, without the skills' own failures."""
    if learner.n != task.n_dishes:
        raise ValueError(f"the learner has {learner.n} dishes, the task {task.n_dishes}")
    total = 0.0
    for targets, weight in target_draws(task.n_dishes).items():
        placed = np.zeros(task.n_dishes, dtype=bool)
        while not placed.all():
            j = learner.best_dish(placed, targets, np.flatnonzero(~placed))
            clear = task.blocker is None or bool(placed[task.blocker]) or j == task.blocker
            if task.violation(j, targets, placed, clear) is not None:
                break
            placed[j] = True
        else:
            total += weight
    return total


def _env(task: tuple[int, int, int], params: dict[str, np.ndarray]):
    n, d, s = task
    world = order_world(n, d, s)
    skills = {kind: make_skill("grip", kind, world, 0, p if len(p) else None) for kind, p in params.items()}
    return order_high_level_env(skills, n, d, s)


def random_success(task: tuple[int, int, int], params: dict[str, np.ndarray], episodes: int, seed: int,
                   first_seed: int) -> list[bool]:
    """Per world episode (reset seeds ``first_seed + i``, ``i < episodes``): whether a uniform choice among
    the allowed options (generator seeded by ``seed``) cleared it (``info["is_success"]``)."""
    env, _ = _env(task, params)
    rng = np.random.default_rng(seed)
    choose = lambda obs, mask: int(rng.choice(np.flatnonzero(mask)))  # noqa: E731
    return [bool(run_decisions(env, choose, seed=first_seed + i)["success"]) for i in range(episodes)]


def transfer_run(job: tuple[TransferConfig, int, int, dict[str, np.ndarray]]) -> dict[str, Any]:
    """One (task, seed) run of the transferred hierarchy (module docstring)."""
    cfg, k, seed, params = job
    t0 = time.time()
    task = cfg.tasks[k]
    env, _ = _env(task, params)
    eval_env, _ = _env(task, params)
    truth = env.env.unwrapped.task
    learner = RankPosterior(truth.n_dishes, env.option_names, noise=cfg.noise, seed=seed)
    curve = []
    for _ in range(cfg.episodes):
        learner.learn(env, total_episodes=1)
        curve.append(round(greedy_order_success(learner, truth), 9))
    steps = np.cumsum([s["steps"] for s in learner.episode_stats]).tolist()
    above = np.asarray(curve) >= cfg.threshold
    stays = [e for e in range(cfg.episodes) if above[e:].all()]
    to = None if not stays else stays[0] + 1
    first = HELDOUT_SEED + 10 ** 4 * k
    heldout = float(np.mean([run_decisions(eval_env, learner.greedy, seed=first + i)["success"]
                             for i in range(cfg.heldout_episodes)]))
    return {"task": task, "k": k, "seed": seed, "curve": curve, "episodes_to": to,
            "steps_to": None if to is None else int(steps[to - 1]), "learn_steps": int(steps[-1]),
            "heldout": heldout, "train_success": [bool(s["success"]) for s in learner.episode_stats],
            "seconds": time.time() - t0}


def _flat_env(task: tuple[int, int, int]):
    return lambda: KitchenOrderEnv(*task, reward="dense")


def flat_run(job: tuple[tuple[int, int, int], int, str, int, int, int]) -> dict[str, Any]:
    """Flat ``algo`` on one task and seed at ``steps`` primitive steps (module docstring)."""
    task, k, algo, steps, seed, eval_episodes = job
    out = flat_success(_flat_env(task), algo, steps, seed, eval_episodes, HELDOUT_SEED + 10 ** 4 * k)
    return {"task": task, "algo": algo, "seed": seed, **{key: out[key] for key in ("success", "steps", "budget")},
            "train_s": out.get("train_s")}


def run(cfg: TransferConfig = TransferConfig(), library: SkillLibrary | None = None,
        progress: bool = True) -> dict[str, Any]:
    """Random choice, transfer runs and flat learners on ``cfg.tasks``; every result (module docstring)."""
    library = library or SkillLibrary()
    t0 = time.time()
    params = library.params
    random = [random_success(task, params, cfg.random_episodes, 0, HELDOUT_SEED + 10 ** 4 * k)
              for k, task in enumerate(cfg.tasks)]
    runs = pool_map(transfer_run, [(cfg, k, s, params) for k in range(len(cfg.tasks)) for s in range(cfg.seeds)],
                cfg.workers)
    if progress:
        for k, task in enumerate(cfg.tasks):
            mine = [r for r in runs if r["k"] == k]
            print(f"  KitchenOrder{task}: random {np.mean(random[k]):.2f}; transfer held-out "
                  f"{np.mean([r['heldout'] for r in mine]):.2f}, episodes to {cfg.threshold} "
                  f"{[r['episodes_to'] for r in mine]}", flush=True)
    pipeline = {k: library.skill_steps + int(np.median([r["learn_steps"] for r in runs if r["k"] == k]))
                for k in range(len(cfg.tasks))}
    full_steps = {k: matched_budget(v, cfg.flat_factor) for k, v in pipeline.items()}
    flat_jobs, budgets = [], {}
    for k in range(cfg.flat_tasks):
        for algo in ("ppo", "sac"):
            steps = full_steps[k] if cfg.full else cfg.flat_steps[algo]
            budgets[(k, algo)] = steps
            flat_jobs += [(cfg.tasks[k], k, algo, steps, s, cfg.flat_eval_episodes) for s in range(cfg.flat_seeds)]
    flat = pool_map(flat_run, flat_jobs, cfg.workers)
    return {"config": cfg, "random": random, "runs": runs, "flat": flat, "skill_steps": library.skill_steps,
            "pipeline_steps": pipeline, "full_flat_steps": full_steps,
            "flat_budgets": {f"{k}:{a}": v for (k, a), v in budgets.items()}, "library_loads": library.loads,
            "seconds": time.time() - t0}


def smoke_config(**changes: Any) -> TransferConfig:
    """A tiny configuration for tests: one 3-dish task, two seeds, no flat learners."""
    base = TransferConfig(tasks=((3, 2, 7),), seeds=2, episodes=4, heldout_episodes=2, random_episodes=2,
                          flat_tasks=0, workers=1)
    return replace(base, **changes)
