"""The lecture pendulum: episodic natural actor-critic against REINFORCE, episodes to a return level.

World: ``gymnasium.make("worlds/Pendulum-v0")`` (100 steps from hanging at rest, 3 torques
−5/0/5, cost ``(θ − π)² + 0.01ω² + 0.00001u²``).  Policy: :class:`skills.policies.SoftmaxPolicy`
over the periodic features ``(cos, sin)(kθ + lπω/ω_max)``, ``k, l ∈ {0, 1, 2}`` (54
parameters, all zero: the uniform policy).  Measure: the undiscounted return ``Σ_t r_t``
of each learning episode; a run reaches the level at the first episode ``n ≥ window``
whose last ``window`` returns average at least ``threshold``.  A run stops there or
at ``budget`` episodes (then it has not reached the level: ∞).

* REINFORCE, as :func:`skillworks.experiments.course.pendulum_reinforce` runs it: plain SGD,
  ``γ = 0.99``, step 1e-7 without a baseline, step 1e-6 with the linear TD(0) value baseline
  on the same features (``α = 0.01``); one episode per update.
* Episodic NAC (:class:`skills.natural.EpisodicNAC`; Peters & Schaal 2008, "Natural
  Actor-Critic"): ``γ = 1`` (the undiscounted return the level is measured on), 10
  episodes per regression, ridge 1e-3, ``θ ← θ + 0.1·w``.

The default level −740 is the return REINFORCE with its baseline reaches at the end of the
course's 1000-episode budget: over seeds 1–5 the mean of its last 100 of 1000 episodes is
−763, −749, −698, −721, −735 (median −735), and its 20-episode moving mean first reaches
−740 at episodes 913, 788, 346, 556, 833.  Without a baseline the same means are −824 to
−835.  The uniform policy scores about −858, hanging still −987 (``100·π²``).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import gymnasium as gym
import numpy as np
from tqdm.auto import tqdm

import worlds  # noqa: F401  (registers worlds/…)
from options.core.checks import check_count
from options.core.protocol import Learner
from options.core.values import TD0, Linear
from skills.gradients import Reinforce
from skills.natural import EpisodicNAC
from skills.policies import PeriodicFeatures, SoftmaxPolicy

SEEDS = (1, 2, 3, 4, 5)
THRESHOLD = -740.0
WINDOW = 20
BUDGET = 1000

METHODS = ("episodic NAC", "REINFORCE with baseline", "REINFORCE without baseline")


def episodes_to_level(returns: Sequence[float], threshold: float = THRESHOLD, window: int = WINDOW) -> float:
    """The first ``n ≥ window`` with ``mean(returns[n − window:n]) ≥ threshold``; ``inf`` if there is none."""
    window = check_count(window, "window", optional=False)
    r = np.asarray(returns, dtype=float)
    if len(r) < window:
        return float("inf")
    means = np.convolve(r, np.ones(window) / window, mode="valid")      # means[i] = mean(r[i:i + window])
    hit = np.flatnonzero(means >= threshold)
    return float(hit[0] + window) if hit.size else float("inf")


def make_learner(method: str, env: Any, seed: int) -> Learner:
    """The learner of ``method`` (one of :data:`METHODS`) with the set-up of the module docstring."""
    if method == "episodic NAC":
        return EpisodicNAC(env, SoftmaxPolicy(seed=seed), gamma=1.0, lr=0.1, episodes_per_update=10, ridge=1e-3,
                           seed=seed)
    if method == "REINFORCE with baseline":
        feats = PeriodicFeatures()

        def psi(obs):
            return feats(np.asarray(obs, dtype=float)).numpy()

        return Reinforce(env, SoftmaxPolicy(seed=seed), gamma=0.99, lr=1e-6, optimizer="sgd",
                         baseline=TD0(Linear(psi, feats.dim), alpha=0.01), seed=seed)
    if method == "REINFORCE without baseline":
        return Reinforce(env, SoftmaxPolicy(seed=seed), gamma=0.99, lr=1e-7, optimizer="sgd", seed=seed)
    raise ValueError(f"method must be one of {list(METHODS)}, got {method!r}")


def _stop_at_level(returns: list[float], threshold: float, window: int) -> Callable[[dict], bool]:
    def callback(stats: dict) -> bool:
        returns.append(stats["reward_sum"])
        return not (len(returns) >= window and np.mean(returns[-window:]) >= threshold)
    return callback


def run_method(method: str, seed: int, threshold: float = THRESHOLD, window: int = WINDOW,
               budget: int = BUDGET) -> dict[str, Any]:
    """One run: ``episodes`` to the level (∞ if not within ``budget``) and the undiscounted ``returns``."""
    env = gym.make("worlds/Pendulum-v0")
    returns: list[float] = []
    make_learner(method, env, seed).learn(env, total_episodes=check_count(budget, "budget", optional=False),
                                          callback=_stop_at_level(returns, threshold, window))
    return {"episodes": episodes_to_level(returns, threshold, window), "returns": returns}


def pendulum_nac_vs_reinforce(seeds: Sequence[int] = SEEDS, threshold: float = THRESHOLD, window: int = WINDOW,
                              budget: int = BUDGET, methods: Sequence[str] = METHODS,
                              progress: bool = False) -> dict[str, Any]:
    """Per method: episodes to the level per seed and their median; ``ratio`` = REINFORCE (baseline) / NAC."""
    out: dict[str, Any] = {"threshold": float(threshold), "window": int(window), "budget": int(budget),
                           "seeds": [int(s) for s in seeds]}
    bar = tqdm(total=len(methods) * len(seeds), desc="natural-gradient runs", leave=False, disable=not progress)
    for method in methods:
        runs = []
        for s in seeds:
            runs.append(run_method(method, s, threshold, window, budget))
            bar.update()
        eps = [r["episodes"] for r in runs]
        out[method] = {"episodes": eps, "median": float(np.median(eps)),
                       "last_window_mean": [float(np.mean(r["returns"][-window:])) for r in runs]}
    if "episodic NAC" in out and "REINFORCE with baseline" in out:
        nac, ref = out["episodic NAC"]["median"], out["REINFORCE with baseline"]["median"]
        out["ratio"] = ref / nac if np.isfinite(ref) and np.isfinite(nac) else None
    bar.close()
    return out
