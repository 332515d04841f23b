"""Flat deep-RL baselines beside a hierarchy, and the budget rule that matches their primitive steps.

* :func:`flat_success` trains a stable-baselines3 agent (Raffin, Hill, Gleave, Kanervisto, Ernestus &
  Dormann, 2021, "Stable-Baselines3: Reliable Reinforcement Learning Implementations", JMLR 22) — PPO
  (Schulman, Wolski, Dhariwal, Radford & Klimov, 2017, "Proximal Policy Optimization Algorithms") or SAC
  (Haarnoja, Zhou, Abbeel & Levine, 2018, "Soft Actor-Critic: Off-Policy Maximum Entropy Deep Reinforcement
  Learning with a Stochastic Actor", ICML), both with ``MlpPolicy`` and the library's default
  hyper-parameters unless given — on the primitive actions of an env, then reports its greedy
  (deterministic) success rate

      success = (1/E) Σ_{i<E} s_i,   s_i = info["is_success"] at the end of episode i if the env sets it,
                                          else whether episode i ended by termination (not truncation),

  over ``E = eval_episodes`` episodes reset with the seeds ``eval_seed + i``; :func:`flat_seeds` runs it for
  several seeds in worker processes.
* :func:`matched_budget` is the budget rule: a flat learner gets ``factor ×`` the primitive steps
  of the hierarchical pipeline it is compared with, ``flat = factor · hierarchy``; :class:`BudgetReport`
  records both sides, ``hierarchy = skill training + high level``, and :func:`flat_budget` applies the rule
  to the whole pipeline or, as a cheaper rule, to the high level alone (the skills counted as given).

stable-baselines3 is an optional dependency (``pip install skillworks[sb3]``); it is imported when
:func:`flat_success` runs.
"""

from __future__ import annotations

import time
from dataclasses import asdict, dataclass
from typing import Any, Literal
from collections.abc import Callable, Sequence

import gymnasium as gym
import numpy as np

from options.core.checks import check_count, check_natural
from skillworks.processes import pool_map

__all__ = ["ALGOS", "COUNTS", "BudgetReport", "flat_budget", "flat_seeds", "flat_success", "greedy_evaluation",
           "matched_budget"]

ALGOS = ("ppo", "sac")
"""The flat learners :func:`flat_success` trains."""


def matched_budget(hierarchy_steps: int, factor: int = 10) -> int:
    """The flat learner's primitive-step budget: ``factor · hierarchy_steps``.

    ``hierarchy_steps`` counts every primitive step the hierarchical pipeline took (skill training plus
    high-level learning); both arguments are positive integers, else ``ValueError`` naming them.
    """
    return check_count(factor, "factor", optional=False) * check_count(hierarchy_steps, "hierarchy_steps",
                                                                        optional=False)


COUNTS = ("pipeline", "high_level")
"""What a :class:`BudgetReport` multiplies: the whole pipeline (skill training + high level) or the high level
alone (the skills counted as given)."""


@dataclass(frozen=True)
class BudgetReport:
    """Both budgets of one comparison, in primitive steps: ``hierarchy_steps = skill_steps + high_level_steps``
    and ``flat_steps = factor · counted`` (:func:`matched_budget`), where ``counted = hierarchy_steps`` when
    ``counts == "pipeline"`` and ``counted = high_level_steps`` when ``counts == "high_level"``.

    :meth:`matched` builds the report from the two parts of the hierarchy's budget; :attr:`rule` says it in words.
    """

    hierarchy_steps: int
    skill_steps: int
    high_level_steps: int
    flat_steps: int
    factor: int
    counts: str = "pipeline"

    def __post_init__(self) -> None:
        if self.counts not in COUNTS:
            raise ValueError(f"counts must be one of {list(COUNTS)}, got {self.counts!r}")
        for name in ("skill_steps", "high_level_steps"):
            check_natural(getattr(self, name), name)
        hierarchy = check_count(self.hierarchy_steps, "hierarchy_steps", optional=False)
        if hierarchy != self.skill_steps + self.high_level_steps:
            raise ValueError(f"hierarchy_steps must equal skill_steps + high_level_steps = "
                             f"{self.skill_steps + self.high_level_steps}, got {self.hierarchy_steps!r}")
        counted, name = ((hierarchy, "hierarchy_steps") if self.counts == "pipeline"
                         else (check_count(self.high_level_steps, "high_level_steps", optional=False),
                               "high_level_steps"))
        if self.flat_steps != matched_budget(counted, self.factor):
            raise ValueError(f"flat_steps must equal factor * {name} = {self.factor * counted}, "
                             f"got {self.flat_steps!r}")

    @classmethod
    def matched(cls, skill_steps: int, high_level_steps: int, factor: int = 10,
                counts: str = "pipeline") -> BudgetReport:
        """The report of a hierarchy that spent ``skill_steps + high_level_steps`` primitive steps."""
        skill = check_natural(skill_steps, "skill_steps")
        high = check_natural(high_level_steps, "high_level_steps")
        if counts not in COUNTS:
            raise ValueError(f"counts must be one of {list(COUNTS)}, got {counts!r}")
        if counts == "high_level":
            check_count(high, "high_level_steps", optional=False)
        flat = matched_budget(skill + high if counts == "pipeline" else high, factor)
        return cls(skill + high, skill, high, flat, int(factor), counts)

    @property
    def rule(self) -> str:
        """The rule in words, e.g. ``"10x (skill training + high level)"``."""
        return f"{self.factor}x " + ("(skill training + high level)" if self.counts == "pipeline"
                                     else "high level (skills counted as given)")

    def as_dict(self) -> dict[str, Any]:
        """The fields by name (JSON-ready)."""
        return asdict(self)

    def figure_keys(self) -> dict[str, Any]:
        """The budgets as the extra keys of a benchmark figure line: the fields and ``budget_rule`` (:attr:`rule`)."""
        return {**self.as_dict(), "budget_rule": self.rule}


def greedy_evaluation(model: Any, make_env: Callable[[], gym.Env], episodes: int, seed: int) -> tuple[float, float]:
    """``(success, mean return)`` of ``model`` acting deterministically on ``episodes`` episodes reset with the
    seeds ``seed + i``: the fraction completed (module docstring) and the mean undiscounted episode return.
    All episodes step together, one forward pass per step."""
    episodes = check_count(episodes, "episodes", optional=False)
    envs = [make_env() for _ in range(episodes)]
    obs = np.stack([np.asarray(env.reset(seed=seed + i)[0]) for i, env in enumerate(envs)])
    live = np.ones(episodes, bool)
    wins = np.zeros(episodes, bool)
    returns = np.zeros(episodes)
    while live.any():
        actions, _ = model.predict(obs, deterministic=True)
        for i in np.flatnonzero(live):
            obs[i], reward, terminated, truncated, info = envs[i].step(actions[i])
            returns[i] += float(reward)
            if terminated or truncated:
                live[i] = False
                wins[i] = bool(info["is_success"]) if "is_success" in info else bool(terminated)
    for env in envs:
        env.close()
    return float(wins.mean()), float(returns.mean())


def _algorithm(algo: str, action_space: gym.Space):
    if algo not in ALGOS:
        raise ValueError(f"algo must be one of {list(ALGOS)}, got {algo!r}")
    if algo == "sac" and not isinstance(action_space, gym.spaces.Box):
        raise ValueError(f"algo 'sac' needs a continuous Box action space, got {action_space!r}")
    from stable_baselines3 import PPO, SAC

    return PPO if algo == "ppo" else SAC


def flat_success(make_env: Callable[[], gym.Env], algo: Literal["ppo", "sac"], total_steps: int, seed: int,
                 eval_episodes: int = 30, eval_seed: int = 100_000, *, n_envs: int = 1, checkpoints: int = 1,
                 **algo_kwargs: Any) -> dict:
    """Train ``algo`` (stable-baselines3, ``MlpPolicy``) for ``total_steps`` primitive steps on ``n_envs``
    copies of ``make_env()``, seeded with ``seed``; return its greedy success (module docstring).

    ``algo_kwargs`` go to the algorithm's constructor (e.g. ``n_steps=256`` for PPO); defaults otherwise.
    SAC needs a ``Box`` action space.  With ``checkpoints = K > 1`` the policy is also evaluated after
    ``⌈k · total_steps / K⌉`` steps for ``k < K`` on ``min(eval_episodes, max(10, eval_episodes // 5))``
    episodes.  Training runs with ``torch.set_num_threads(1)``.

    Returns ``{"algo", "seed", "success", "return", "steps", "budget", "train_s", "curve"}``: ``return`` is the
    mean undiscounted return of the evaluation episodes, ``steps`` the number of
    primitive steps actually trained (rollouts are collected whole, so it can exceed ``budget =
    total_steps``), ``train_s`` the training wall time in seconds (evaluation excluded) and ``curve`` the
    ``[steps, success]`` pairs of every evaluation, the last one that of the trained policy.
    """
    total_steps = check_count(total_steps, "total_steps", optional=False)
    eval_episodes = check_count(eval_episodes, "eval_episodes", optional=False)
    n_envs = check_count(n_envs, "n_envs", optional=False)
    checkpoints = check_count(checkpoints, "checkpoints", optional=False)
    seed, eval_seed = check_natural(seed, "seed"), check_natural(eval_seed, "eval_seed")
    probe = make_env()
    algorithm = _algorithm(algo, probe.action_space)
    probe.close()

    import torch
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.env_util import make_vec_env

    torch.set_num_threads(1)
    marks = [-(-k * total_steps // checkpoints) for k in range(1, checkpoints)]
    curve: list[list[float]] = []
    eval_s = [0.0]
    partial = min(eval_episodes, max(10, eval_episodes // 5))

    class Checkpoints(BaseCallback):
        def _on_step(self) -> bool:
            if marks and self.num_timesteps >= marks[0]:
                marks.pop(0)
                t = time.perf_counter()
                curve.append([int(self.num_timesteps), greedy_evaluation(self.model, make_env, partial, eval_seed)[0]])
                eval_s[0] += time.perf_counter() - t
            return True

    t0 = time.perf_counter()
    venv = make_vec_env(make_env, n_envs=n_envs, seed=seed)
    model = algorithm("MlpPolicy", venv, seed=seed, device="cpu", verbose=0, **algo_kwargs)
    model.learn(total_timesteps=total_steps, callback=Checkpoints() if checkpoints > 1 else None)
    train_s = time.perf_counter() - t0 - eval_s[0]
    venv.close()
    success, mean_return = greedy_evaluation(model, make_env, eval_episodes, eval_seed)
    curve.append([int(model.num_timesteps), success])
    return {"algo": algo, "seed": seed, "success": success, "return": mean_return, "steps": int(model.num_timesteps),
            "budget": total_steps, "train_s": train_s, "curve": curve}


def _flat_job(job: tuple) -> dict:
    make_env, algo, total_steps, seed, eval_episodes, eval_seed, kwargs = job
    return flat_success(make_env, algo, total_steps, seed, eval_episodes, eval_seed, **kwargs)


def flat_seeds(make_env: Callable[[], gym.Env], algo: Literal["ppo", "sac"], total_steps: int, seeds: Sequence[int],
               eval_episodes: int = 30, eval_seed: int = 100_000, eval_stride: int = 1000, workers: int = 1,
               **kwargs: Any) -> list[dict]:
    """:func:`flat_success` for every seed ``s`` of ``seeds`` (evaluated from ``eval_seed + eval_stride · s``),
    in ``workers`` processes that end with this one (:func:`skillworks.processes.pool_map`); ``make_env``
    must pickle (a class or a ``functools.partial``) when ``workers > 1``.  ``kwargs`` go to :func:`flat_success`."""
    workers = check_count(workers, "workers", optional=False)
    eval_seed, eval_stride = check_natural(eval_seed, "eval_seed"), check_natural(eval_stride, "eval_stride")
    jobs = [(make_env, algo, total_steps, check_natural(s, "seed"), eval_episodes, eval_seed + eval_stride * int(s),
             kwargs) for s in seeds]
    if not jobs:
        raise ValueError(f"seeds must name at least one seed, got {seeds!r}")
    return pool_map(_flat_job, jobs, workers)


def flat_budget(skill_steps: int, high_level_steps: int, full: bool, flat_steps: int | None = None,
                factor: int = 10) -> tuple[int, dict[str, Any]]:
    """The flat learners' primitive steps per seed and the figure keys recording both budgets.

    With ``full``: ``factor ×`` the whole pipeline, ``skill_steps + high_level_steps``; otherwise ``factor ×``
    the high level alone (the skills counted as given).  ``flat_steps`` overrides the rule (its keys then
    say so and keep the rule's figure as ``rule_flat_steps``).
    """
    report = BudgetReport.matched(skill_steps, high_level_steps, factor, "pipeline" if full else "high_level")
    keys = report.figure_keys()
    if flat_steps is None:
        return report.flat_steps, keys
    flat_steps = check_count(flat_steps, "flat_steps", optional=False)
    keys.update(flat_steps=flat_steps, budget_rule="fixed by the caller", rule_flat_steps=report.flat_steps)
    return flat_steps, keys
