"""Course reproductions: direct policy search and policy gradients on the lecture's tasks.

Run ``skillworks course [--tasks particle mountaincar pendulum cartpole qlearning natural seds]``
(all by default).  Each function returns its numbers so the tests can call the fast ones;
the run folder gets ``results.json`` (task by task: a resumed run skips the finished
ones), ``summary.md``, and each task's numbers as rows ``{task, metric, step, value}``
of ``metrics.csv`` and TensorBoard scalars ``task=<task>/metric=<metric>/value``
(:func:`result_rows`, :class:`skillworks.runs.RunFolder`).

1. particle — ES on the unstructured vs the structured policy, 5 seeds: episodes to a
   return ≥ −57.615 (the structured policy gets there far sooner).
2. mountaincar — continuous mountain car (gymnasium), linear policy ``u = w·s + b``,
   lecture ES (population 100, 10 elites, μ0 = 1): first return > 90.
3. pendulum — the softmax periodic-feature policy on the lecture pendulum, REINFORCE
   without (step 1e-7) and with a value baseline (step 1e-6, baseline TD(0) step 0.01).
4. cartpole — REINFORCE with a small MLP trained until the last 100 episodes average
   ≥ 475 steps (Gymnasium's CartPole-v1 threshold) or 1000 episodes; reported: the first
   500-step episode, the criterion episode and the greedy policy's mean length over 100
   episodes.  The hand-written "push toward the lean" policy averages ~42 steps.
5. qlearning — the course project: tabular Q-learning (``options.learners.QLearning``)
   on a discretised pendulum swings it up and holds it.
6. natural — the episodic natural actor-critic against REINFORCE with and without a
   baseline on the lecture pendulum: episodes until the last 20 returns average ≥ −740
   (:mod:`skillworks.experiments.pendulum_natural`).
7. seds — SEDS and DMP hallway skills in the continuous four rooms from held-out, far and
   door starts (:mod:`skillworks.tasks.hallway.seds`).
"""

from __future__ import annotations

import json
import os
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any, Literal

import gymnasium as gym
import numpy as np
from tqdm.auto import tqdm

import worlds  # noqa: F401  (registers worlds/…)
from worlds.validation import declare_fields

from options.learners import QLearning
from options.core.transition import Transition
from options.core.values import TD0, Linear
from skills import optimizers as O
from skills.gradients import Reinforce, ReinforceConfig
from skills.policies import (LinearPolicy, MLPPolicy, PeriodicFeatures, SoftmaxPolicy, particle_structured,
                             particle_unstructured)
from worlds.particle import SOLVED_RETURN, batch_rollout

from ..commands import Command, check_seed, doc_summary, experiment_main
from ..runs import RunFolder, default_run_dir
from .pendulum_natural import METHODS as NATURAL_METHODS
from .pendulum_natural import pendulum_nac_vs_reinforce
from skillworks.tasks.hallway.seds import SedsHallwayConfig
from skillworks.tasks.hallway.seds import run as run_seds
from options.core.checks import check_count

SEEDS = (1, 2, 3, 4, 5)


# --------------------------------------------------------------------------- 1. particle
def particle(seeds=SEEDS, budget: int = 600, progress: bool = False) -> dict[str, list[float]]:
    """Episodes to solve (∞: not within ``budget``, by default the lecture's 30 iterations × 20) for the
    lecture ES (σ form, N = 20, λ = 5, σ0 = 1) and lq-CMA-ES."""
    out: dict[str, list[float]] = {}
    bar = tqdm(total=4 * len(seeds), desc="particle runs", leave=False, disable=not progress)
    for name, policy, x0 in (("structured", particle_structured(), np.zeros(6)),
                             ("unstructured", particle_unstructured(), np.ones(6))):
        def returns(X, policy=policy):
            return batch_rollout(lambda states, X=X, policy=policy: policy.batch_act(X, states), n=len(X), invalid="nan")

        for opt_name, make in (("lecture ES", lambda s, x0=x0: O.LectureES(x0, 1.0, 20, 5, "sigma", seed=s)),
                               ("lq-CMA-ES", lambda s, x0=x0: O.CMAES(x0, 0.3, seed=s, surrogate=True))):
            eps = []
            for s in seeds:
                r = O.maximize(None, make(s), max_evals=budget, batch=returns, target=SOLVED_RETURN, progress=False)
                eps.append(float(r.solved_at) if r.solved_at else float("inf"))
                bar.update()
            out[f"{opt_name} / {name}"] = eps
    bar.close()
    return out


# --------------------------------------------------------------------------- 2. mountain car
def mountaincar(seed: int = 0, popsize: int = 100, n_elite: int = 10, max_iter: int = 10,
                progress: bool = False) -> dict:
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
                     max_iter=max_iter, target=90.0, progress=progress)
    return {"solved_at": res.solved_at, "best_return": res.value, "episodes": res.n_evals}


# --------------------------------------------------------------------------- 3. pendulum
def pendulum_reinforce(episodes: int = 1000, seed: int = 0, progress: bool = False) -> dict[str, float]:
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
        learner.learn(env, total_episodes=episodes, progress_bar=progress)
        tail = [s["reward_sum"] for s in learner.episode_stats[-max(1, episodes // 10):]]   # undiscounted
        out[name] = float(np.mean(tail))
    return out


# --------------------------------------------------------------------------- 4. cartpole
CARTPOLE_SOLVED = float(gym.spec("CartPole-v1").reward_threshold)
"""Gymnasium's CartPole-v1 reward threshold (475): solved when 100 consecutive episodes average this many steps."""

CARTPOLE_REINFORCE = ReinforceConfig(gamma=0.99, lr=1e-2, normalize_advantages=True, lr_decay=0.997,
                                     truncation_value=100.0)
"""The course's CartPole REINFORCE (one episode per update, Adam, normalised advantages): a return cut by
the 500-step time limit ends with ``1/(1 − γ) = 100``, and the step decays ``α_k = 0.01·0.997^k``."""

FIRST_500_REINFORCE = ReinforceConfig(gamma=0.99, lr=1e-2, normalize_advantages=True)
"""The earlier protocol's REINFORCE: a fixed step 0.01, stopped at the first 500-step episode."""


def lean_policy(obs) -> int:
    """Push toward the side the pole leans to."""
    return int(obs[2] > 0)


def criterion_episode(lengths: Sequence[float], window: int = 100, threshold: float = CARTPOLE_SOLVED) -> int | None:
    """The first episode count ``n ≥ window`` with ``mean(lengths[n − window : n]) ≥ threshold``, else ``None``.

    Gymnasium's "solved" rule for CartPole-v1 (the mean length of the last 100 episodes
    reaches the reward threshold 475).  Window sums are compared with ``threshold·window``
    (exact for integer lengths).
    """
    window = check_count(window, "window", optional=False)
    x = np.asarray(lengths, dtype=float)
    if x.ndim != 1:
        raise ValueError(f"lengths must be a flat sequence, got shape {x.shape}")
    if len(x) < window:
        return None
    c = np.concatenate([[0.0], np.cumsum(x)])
    hits = np.flatnonzero(c[window:] - c[:-window] >= threshold * window)
    return int(hits[0]) + int(window) if len(hits) else None


def mean_length(act: Callable[[Any], Any], episodes: int = 100, seed: int = 0) -> float:
    """Mean CartPole-v1 episode length of ``act(obs) → action``; episode ``i`` is reset with seed ``seed + i``."""
    env = gym.make("CartPole-v1")
    lengths = []
    for i in range(episodes):
        obs, _ = env.reset(seed=seed + i)
        n, done = 0, False
        while not done:
            obs, _, term, trunc, _ = env.step(act(obs))
            n += 1
            done = term or trunc
        lengths.append(n)
    return float(np.mean(lengths))


def greedy_mean_length(learner: Any, episodes: int = 100, seed: int = 0) -> float:
    """:func:`mean_length` of the learner's deterministic policy ``predict(obs, deterministic=True)``."""
    return mean_length(lambda obs: learner.predict(obs, deterministic=True)[0], episodes, seed)


def cartpole_reinforce(seed: int = 0, episodes: int = 1000, config: ReinforceConfig = CARTPOLE_REINFORCE,
                       stop: Literal["criterion", "first_500"] = "criterion", window: int = 100,
                       eval_episodes: int = 100, progress: bool = False) -> dict[str, Any]:
    """REINFORCE with a (32,) tanh MLP on CartPole-v1 for at most ``episodes`` episodes.

    ``stop="criterion"`` trains until :func:`criterion_episode` (the last ``window``
    episodes average ≥ 475 steps); ``"first_500"`` until the first 500-step episode.
    Afterwards the greedy policy is evaluated over ``eval_episodes`` episodes
    (:func:`greedy_mean_length`, reset seeds ``seed + 10⁶ + i``).  Returns the first
    500-step episode, the criterion episode (``None``: not met), the episodes trained,
    the last-``window`` mean and the greedy mean.
    """
    if stop not in ("criterion", "first_500"):
        raise ValueError(f"stop must be 'criterion' or 'first_500', got {stop!r}")
    env = gym.make("CartPole-v1")
    learner = Reinforce(env, MLPPolicy(4, 2, hidden=(32,), seed=seed), **asdict(config), seed=seed)
    lengths: list[int] = []

    def keep_going(stats: dict[str, Any]) -> bool:
        lengths.append(stats["steps"])
        if stop == "first_500":
            return stats["steps"] < 500
        return criterion_episode(lengths[-window:], window) is None

    learner.learn(env, total_episodes=episodes, callback=keep_going, progress_bar=progress)
    first = next((i + 1 for i, n in enumerate(lengths) if n >= 500), None)
    return {"first_500_at": first, "criterion_at": criterion_episode(lengths, window),
            "episodes": len(lengths), "last_mean": float(np.mean(lengths[-window:])),
            "greedy_mean": greedy_mean_length(learner, eval_episodes, seed + 10 ** 6)}


def cartpole(episodes: int = 1000, seed: int = 0, progress: bool = False) -> dict[str, Any]:
    """The lean policy's mean length (100 episodes) vs REINFORCE (:func:`cartpole_reinforce`, trained to the criterion).

    What makes REINFORCE meet the criterion and stay (:data:`CARTPOLE_REINFORCE`): the
    episode at which the last 100 average ≥ 475 over seeds 0–9 (budget 1000 episodes; the
    settings were chosen on these seeds, :mod:`benchmarks._course_cartpole` measures others):

    ============================================  ======  ==================  ==========
    setting (all: Adam, α = 0.01, normalised)     median  range               over 400
    ============================================  ======  ==================  ==========
    fixed step, ``G_T = 0`` (the earlier run)     413     284 – never (1)     5 of 10
    step decay 0.997 per update                   352     193 – 467           4 of 10
    truncated returns end with ``1/(1 − γ)``      227     166 – 531           4 of 10
    both (:data:`CARTPOLE_REINFORCE`)             267     178 – 758           1 of 10
    ============================================  ======  ==================  ==========

    The time limit is what unsettles plain REINFORCE: with ``G_T = 0`` at the 500-step
    cut, the last ~100 steps of a perfect episode have returns ``(1 − γ^{500−t})/(1 − γ)``
    far below the rest, their normalised advantages are negative, and each update pushes
    the policy away from the actions that balanced the pole, so the policy that first
    reaches 500 steps (episode ≈ 95) falls back.  Ending the cut return with the value of
    balancing for ever, ``1/(1 − γ)``, makes every return of a perfect episode 100 and
    its normalised advantages ≈ 0 (partial-episode bootstrapping: Pardo, Tavakoli, Levdik
    & Kormushev 2018, "Time Limits in Reinforcement Learning"); the step decay damps the
    remaining noise of the single-episode updates and so cuts the slow seeds.
    """
    res = cartpole_reinforce(seed, episodes, progress=progress)
    return {"lean_mean_steps": mean_length(lean_policy, 100, seed)} | {f"reinforce_{k}": v for k, v in res.items()}


# --------------------------------------------------------------------------- 5. Q-learning swing-up
def discretise(obs, n_theta: int = 24, n_omega: int = 24, omega_max: float = 8.0) -> int:
    """Index of the (θ, ω) cell on a uniform ``n_theta × n_omega`` grid over [0, 2π) × [−ω_max, ω_max]."""
    i = min(int(obs[0] / (2 * np.pi) * n_theta), n_theta - 1)
    j = min(max(int((obs[1] + omega_max) / (2 * omega_max) * n_omega), 0), n_omega - 1)
    return i * n_omega + j


def qlearning_swingup(episodes: int = 3000, seed: int = 0, hold: int = 20, progress: bool = False) -> dict:
    """Tabular Q-learning (ε = 0.1, α = 0.2, γ = 0.99); greedy evaluation: final angle error over the last steps."""
    env = gym.make("worlds/Pendulum-v0", max_steps=200)
    q = QLearning(24 * 24, 3, alpha=0.2, epsilon=0.1, seed=seed)
    obs, _ = env.reset(seed=seed)
    for _ in tqdm(range(episodes), desc="Q-learning episodes", leave=False, disable=not progress):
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
        obs, _, term, trunc, _ = env.step(q.predict(discretise(obs), deterministic=True)[0])
        errors.append(abs(obs[0] - np.pi))
        done = term or trunc
    first_up = next((i for i, e in enumerate(errors) if e < 0.3), None)
    return {"first_upright_step": first_up, "max_error_last_steps": float(np.max(errors[-hold:])),
            "held": bool(np.max(errors[-hold:]) < 0.3)}


# --------------------------------------------------------------------------- the run
# --------------------------------------------------------------------------- 6–7. natural gradients, SEDS
def _finite_or_none(values: Sequence[float]) -> list[float | None]:
    return [float(v) if np.isfinite(v) else None for v in values]


def natural_pendulum(seed: int = 0, seeds: int = 5, progress: bool = False) -> dict[str, Any]:
    """Episodes to the level of :mod:`.pendulum_natural` per seed (``None``: not within the budget), by method."""
    out = pendulum_nac_vs_reinforce(seeds=tuple(range(seed + 1, seed + 1 + seeds)), progress=progress)
    flat: dict[str, Any] = {"threshold": out["threshold"], "ratio": out.get("ratio")}
    for method in NATURAL_METHODS:
        flat[f"{method} episodes"] = _finite_or_none(out[method]["episodes"])
    return flat


def seds_hallway(seed: int = 0, seeds: int = 5, progress: bool = False) -> dict[str, Any]:
    """SEDS and DMP hallway skills' success from held-out, far and door starts (:mod:`skillworks.tasks.hallway.seds`)."""
    out = run_seds(SedsHallwayConfig(seeds=seeds, seed=seed), progress=progress)
    return {k: v for k, v in out.items() if k.endswith(("_success", "_starts")) or k == "seds_fit_error_mean"}


TASKS = ("particle", "mountaincar", "pendulum", "cartpole", "qlearning", "natural", "seds")


@declare_fields()
@dataclass
class CourseConfig:
    """Which course reproductions to run, and their seeds."""

    tasks: tuple[Literal["particle", "mountaincar", "pendulum", "cartpole", "qlearning", "natural", "seds"],
                 ...] = TASKS
    """Reproductions to run, in this order."""
    seed: int = 0
    """Seed of every task (the particle and natural tasks run seeds seed+1 … seed+seeds)."""
    seeds: int = 5
    """Seeds of the particle, natural and seds tasks."""

    def __post_init__(self):
        self.tasks = tuple(self.tasks)
        for name in self.tasks:
            if name not in TASKS:
                raise ValueError(f"unknown task {name!r}; choose from {list(TASKS)}")
        if not self.tasks or self.seeds < 1:
            raise ValueError("need at least one task and one seed")
        check_seed(self)


def _task(name: str, config: CourseConfig, progress: bool) -> dict[str, Any]:
    if name == "particle":
        return particle(seeds=tuple(range(config.seed + 1, config.seed + 1 + config.seeds)), progress=progress)
    if name in ("natural", "seds"):
        return {"natural": natural_pendulum, "seds": seds_hallway}[name](seed=config.seed, seeds=config.seeds,
                                                                        progress=progress)
    return {"mountaincar": mountaincar, "pendulum": pendulum_reinforce, "cartpole": cartpole,
            "qlearning": qlearning_swingup}[name](seed=config.seed, progress=progress)


def _lines(name: str, seconds: float, result: dict[str, Any]) -> list[str]:
    lines = [f"{name} ({seconds:.0f} s):"]
    for k, v in result.items():
        lines.append(f"  {k}: {v if not isinstance(v, list) else [f'{x:.0f}' for x in v]}"
                     + (f"  (median {np.median(v):.0f})" if isinstance(v, list) else ""))
    return lines


def result_rows(task: str, result: dict[str, Any]) -> list[dict[str, Any]]:
    """A task's results as metric rows ``{task, metric, step, value}``: one per number, ``step`` 0.

    A list (the particle task's per-seed episodes) gives one row per element at steps
    0, 1, …; booleans become 0/1; ``None`` (a target not reached) gives no row.
    """
    rows = []
    for metric, value in result.items():
        for step, v in enumerate(value if isinstance(value, (list, tuple)) else [value]):
            if v is not None:
                rows.append({"task": task, "metric": metric, "step": step, "value": float(v)})
    return rows


def run(config: CourseConfig | None = None, run_dir: str | os.PathLike | None = None,
        progress: bool = True, *, tensorboard: bool = True) -> dict[str, Any]:
    """Run ``config.tasks`` in turn into ``run_dir`` (tasks already in ``results.json`` are kept)."""
    config = config or CourseConfig()
    run_dir = Path(run_dir or default_run_dir("course"))
    folder = RunFolder(run_dir, config, tensorboard=tensorboard)
    t0 = time.perf_counter()
    path = run_dir / "results.json"
    results = json.loads(path.read_text(encoding="utf-8")) if path.exists() else {}
    logged = folder.done_keys("task")
    bar = tqdm(config.tasks, desc="course tasks", unit="task", disable=not progress)
    for name in bar:
        bar.set_postfix_str(name)
        if name not in results:
            t = time.perf_counter()
            results[name] = {"seconds": 0.0, "result": _task(name, config, progress)}
            results[name]["seconds"] = time.perf_counter() - t
            tmp = path.with_name(path.name + ".tmp")
            tmp.write_text(json.dumps(results, indent=2, default=float) + "\n", encoding="utf-8")
            os.replace(tmp, path)
            if progress:
                bar.write("\n".join(_lines(name, results[name]["seconds"], results[name]["result"])))
        if (name,) not in logged:
            folder.log_many(result_rows(name, results[name]["result"]) + [
                {"task": name, "metric": "seconds", "step": 0, "value": float(results[name]["seconds"])}])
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
