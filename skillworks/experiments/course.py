"""Course reproductions: direct policy search and policy gradients on the lecture's tasks.

Run ``skillworks course [--tasks particle mountaincar pendulum cartpole qlearning]``
(all by default).  Each function returns its numbers so the tests can call the fast ones;
the run folder gets ``results.json`` (task by task: a resumed run skips the finished
ones) and ``summary.md``.

1. particle — ES on the unstructured vs the structured policy, 5 seeds: episodes to a
   return ≥ −57.615 (the structured policy gets there far sooner).
2. mountaincar — continuous mountain car (gymnasium), linear policy ``u = w·s + b``,
   lecture ES (population 100, 10 elites, μ0 = 1): first return > 90.
3. pendulum — the softmax periodic-feature policy on the lecture pendulum, REINFORCE
   without (step 1e-7) and with a value baseline (step 1e-6, baseline TD(0) step 0.01).
4. cartpole — REINFORCE with a small MLP reaches the 500-step cap; the hand-written
   "push toward the lean" policy averages ~42 steps.
5. qlearning — the course project: tabular Q-learning (``options.learners.QLearning``)
   on a discretised pendulum swings it up and holds it.
"""

from __future__ import annotations

import json
import os
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

import gymnasium as gym
import numpy as np

import worlds  # noqa: F401  (registers worlds/…)
from options.learners import QLearning
from options.transition import Transition
from options.values import TD0, Linear
from skills import optimizers as O
from skills.gradients import Reinforce
from skills.policies import (LinearPolicy, MLPPolicy, PeriodicFeatures, SoftmaxPolicy, particle_structured,
                             particle_unstructured)
from worlds.particle import SOLVED_RETURN, batch_rollout

from ..commands import Command, check_seed, doc_summary, experiment_main
from ..runs import RunFolder, default_run_dir

SEEDS = (1, 2, 3, 4, 5)


# --------------------------------------------------------------------------- 1. particle
def particle(seeds=SEEDS, budget: int = 600) -> dict[str, list[float]]:
    """Episodes to solve (∞: not within ``budget``, by default the lecture's 30 iterations × 20) for the
    lecture ES (σ form, N = 20, λ = 5, σ0 = 1) and lq-CMA-ES."""
    out: dict[str, list[float]] = {}
    for name, policy, x0 in (("structured", particle_structured(), np.zeros(6)),
                             ("unstructured", particle_unstructured(), np.ones(6))):
        def returns(X, policy=policy):
            return batch_rollout(lambda s: policy.batch_act(X, s), n=len(X), invalid="nan")

        for opt_name, make in (("lecture ES", lambda s: O.LectureES(x0, 1.0, 20, 5, "sigma", seed=s)),
                               ("lq-CMA-ES", lambda s: O.CMAES(x0, 0.3, seed=s, surrogate=True))):
            eps = []
            for s in seeds:
                r = O.maximize(None, make(s), max_evals=budget, batch=returns, target=SOLVED_RETURN, progress=False)
                eps.append(float(r.solved_at) if r.solved_at else float("inf"))
            out[f"{opt_name} / {name}"] = eps
    return out


# --------------------------------------------------------------------------- 2. mountain car
def mountaincar(seed: int = 0, popsize: int = 100, n_elite: int = 10, max_iter: int = 10) -> dict:
    """Lecture ES on a linear policy for MountainCarContinuous-v0; episodes until a return > 90."""
    env = gym.make("MountainCarContinuous-v0")
    policy = LinearPolicy(2, 1)
    rng = np.random.default_rng(seed)

    def episode_return(theta) -> float:
        policy.set_params(theta)
        obs, _ = env.reset(seed=int(rng.integers(2 ** 31)))
        total, done = 0.0, False
        while not done:
            obs, r, term, trunc, _ = env.step(policy.act(obs))
            total += r
            done = term or trunc
        return total

    res = O.maximize(episode_return, O.LectureES(np.ones(3), 1.0, popsize, n_elite, "sigma", seed=seed),
                     max_iter=max_iter, target=90.0, progress=False)
    return {"solved_at": res.solved_at, "best_return": res.value, "episodes": res.n_evals}


# --------------------------------------------------------------------------- 3. pendulum
def pendulum_reinforce(episodes: int = 1000, seed: int = 0) -> dict[str, float]:
    """Mean return of the last 10 % of episodes, REINFORCE without vs with a TD(0) value baseline."""
    feats = PeriodicFeatures()

    def psi(obs):
        return feats(np.asarray(obs, dtype=float)).numpy()

    out = {}
    for name, lr, baseline in (("without baseline", 1e-7, None),
                               ("with baseline", 1e-6, TD0(Linear(psi, feats.dim), alpha=0.01))):
        env = gym.make("worlds/Pendulum-v0")
        learner = Reinforce(env, SoftmaxPolicy(seed=seed), gamma=0.99, lr=lr, optimizer="sgd",
                            baseline=baseline, seed=seed)
        learner.learn(env, total_episodes=episodes)
        tail = [s["reward_sum"] for s in learner.episode_stats[-max(1, episodes // 10):]]   # undiscounted
        out[name] = float(np.mean(tail))
    return out


# --------------------------------------------------------------------------- 4. cartpole
def lean_policy(obs) -> int:
    """Push toward the side the pole leans to."""
    return int(obs[2] > 0)


def cartpole(episodes: int = 1000, seed: int = 0) -> dict[str, float]:
    """The lean policy's mean length vs REINFORCE with a (32,) MLP: episodes until a 500-step episode."""
    env = gym.make("CartPole-v1")
    lengths = []
    for i in range(100):
        obs, _ = env.reset(seed=seed + i)
        n, done = 0, False
        while not done:
            obs, _, term, trunc, _ = env.step(lean_policy(obs))
            n += 1
            done = term or trunc
        lengths.append(n)
    learner = Reinforce(env, MLPPolicy(4, 2, hidden=(32,), seed=seed), gamma=0.99, lr=1e-2,
                        normalize_advantages=True, seed=seed)
    learner.learn(env, total_episodes=episodes, callback=lambda stats: stats["steps"] < 500)
    last = learner.episode_stats[-1]["steps"]
    reached = learner.num_episodes if last >= 500 else None
    return {"lean_mean_steps": float(np.mean(lengths)), "reinforce_first_500_at": reached,
            "reinforce_last_length": last}


# --------------------------------------------------------------------------- 5. Q-learning swing-up
def discretise(obs, n_theta: int = 24, n_omega: int = 24, omega_max: float = 8.0) -> int:
    """Index of the (θ, ω) cell on a uniform ``n_theta × n_omega`` grid over [0, 2π) × [−ω_max, ω_max]."""
    i = min(int(obs[0] / (2 * np.pi) * n_theta), n_theta - 1)
    j = min(max(int((obs[1] + omega_max) / (2 * omega_max) * n_omega), 0), n_omega - 1)
    return i * n_omega + j


def qlearning_swingup(episodes: int = 3000, seed: int = 0, hold: int = 20) -> dict:
    """Tabular Q-learning (ε = 0.1, α = 0.2, γ = 0.99); greedy evaluation: final angle error over the last steps."""
    env = gym.make("worlds/Pendulum-v0", max_steps=200)
    q = QLearning(24 * 24, 3, alpha=0.2, epsilon=0.1, seed=seed)
    obs, _ = env.reset(seed=seed)
    for _ in range(episodes):
        obs, _ = env.reset()
        s, done = discretise(obs), False
        while not done:
            a = q.act(s)
            obs, r, term, trunc, _ = env.step(a)
            s2 = discretise(obs)
            q.update(Transition.step(s, a, r, s2, 0.99, term, trunc))
            s, done = s2, term or trunc
    obs, _ = env.reset()
    errors, done = [], False
    while not done:
        obs, _, term, trunc, _ = env.step(q.predict(discretise(obs))[0])
        errors.append(abs(obs[0] - np.pi))
        done = term or trunc
    first_up = next((i for i, e in enumerate(errors) if e < 0.3), None)
    return {"first_upright_step": first_up, "max_error_last_steps": float(np.max(errors[-hold:])),
            "held": bool(np.max(errors[-hold:]) < 0.3)}


# --------------------------------------------------------------------------- the run
TASKS = ("particle", "mountaincar", "pendulum", "cartpole", "qlearning")


@dataclass
class CourseConfig:
    """Which course reproductions to run, and their seeds."""

    tasks: tuple[Literal["particle", "mountaincar", "pendulum", "cartpole", "qlearning"], ...] = TASKS
    """Reproductions to run, in this order."""
    seed: int = 0
    """Seed of every task (the particle task runs seeds seed+1 … seed+seeds)."""
    seeds: int = 5
    """Seeds of the particle task."""

    def __post_init__(self):
        self.tasks = tuple(self.tasks)
        for name in self.tasks:
            if name not in TASKS:
                raise ValueError(f"unknown task {name!r}; choose from {list(TASKS)}")
        if not self.tasks or self.seeds < 1:
            raise ValueError("need at least one task and one seed")
        check_seed(self)


def _task(name: str, config: CourseConfig) -> dict[str, Any]:
    if name == "particle":
        return particle(seeds=tuple(range(config.seed + 1, config.seed + 1 + config.seeds)))
    return {"mountaincar": mountaincar, "pendulum": pendulum_reinforce, "cartpole": cartpole,
            "qlearning": qlearning_swingup}[name](seed=config.seed)


def _lines(name: str, seconds: float, result: dict[str, Any]) -> list[str]:
    lines = [f"{name} ({seconds:.0f} s):"]
    for k, v in result.items():
        lines.append(f"  {k}: {v if not isinstance(v, list) else [f'{x:.0f}' for x in v]}"
                     + (f"  (median {np.median(v):.0f})" if isinstance(v, list) else ""))
    return lines


def run(config: CourseConfig | None = None, run_dir: str | os.PathLike | None = None,
        progress: bool = True, *, tensorboard: bool = True) -> dict[str, Any]:
    """Run ``config.tasks`` in turn into ``run_dir`` (tasks already in ``results.json`` are kept)."""
    config = config or CourseConfig()
    run_dir = Path(run_dir or default_run_dir("course"))
    folder = RunFolder(run_dir, config, tensorboard=tensorboard)
    t0 = time.perf_counter()
    path = run_dir / "results.json"
    results = json.loads(path.read_text(encoding="utf-8")) if path.exists() else {}
    for name in config.tasks:
        if name in results:
            continue
        t = time.perf_counter()
        results[name] = {"seconds": 0.0, "result": _task(name, config)}
        results[name]["seconds"] = time.perf_counter() - t
        tmp = path.with_name(path.name + ".tmp")
        tmp.write_text(json.dumps(results, indent=2, default=float) + "\n", encoding="utf-8")
        os.replace(tmp, path)
        if progress:
            print("\n".join(_lines(name, results[name]["seconds"], results[name]["result"])), flush=True)
    lines = ["# Course reproductions", "", "```"]
    for name in config.tasks:
        lines += _lines(name, results[name]["seconds"], results[name]["result"])
    (run_dir / "summary.md").write_text("\n".join(lines + ["```", ""]), encoding="utf-8")
    folder.close()
    summary = {"run_dir": str(run_dir), "seconds": time.perf_counter() - t0}
    return summary | {name: results[name]["result"] for name in config.tasks}


@dataclass
class CourseCommand(Command[CourseConfig]):
    """``skillworks course``: the config's flags, ``--out``, ``--quiet``."""


def main(argv: list[str] | None = None) -> int:
    """``skillworks course [--tasks ...]``."""
    return experiment_main("course", CourseCommand, run, argv, doc_summary(__doc__))


if __name__ == "__main__":
    sys.exit(main())
