"""DDPG on the pendulums, side by side with stable-baselines3's DDPG at the same hyper-parameters.

Task: train for ``BUDGET`` environment steps, then the mean (undiscounted) return of
10 deterministic evaluation episodes on a separate copy of the world (reset with seed
``10 000 + seed``, then continuing its generator; the same episodes for both
implementations).  The figure is the median of that mean over ``SEEDS``.

Worlds: Gymnasium's ``Pendulum-v1`` (200-step episodes, torque in [−2, 2]) and the
project pendulum with continuous torque, ``worlds.pendulum.PendulumEnv(continuous=True,
reset_mode="uniform")`` (100-step episodes, torque in [−5, 5], uniform starts so that the
10 evaluation episodes differ).

Both implementations get the same hyper-parameters (:data:`HYPER`): stable-baselines3's
rl-zoo values for DDPG on Pendulum (lr 1e-3, buffer 200 000, γ = 0.98, τ = 0.005,
Gaussian noise σ = 0.1 in the unit action box, one update per step, batch 256) except
the networks, 64-64 instead of 400-300, and ``learning_starts`` = 1000 instead of
10 000, so that 5 seeds × 2 worlds × 2 implementations fit in minutes on two CPU cores
(one torch thread per run, two runs at a time).

Ratio: returns here are negative costs, so ``ratio = ours / peer`` is the ratio of the
costs ``(−ours)/(−peer)``: below 1 means our DDPG ends with the lower cost (better).  Beside the
medians: the IQM over the seeds with its 95 % stratified-bootstrap interval, the peer's, and the
probability that a seed of ours ends with a higher return than one of the peer's
(``_report.seed_summary``).

``python -m benchmarks._course_ddpg [--budget N] [--seeds K] [--workers W]`` (run it in
the venv that has stable-baselines3).  At the defaults the 20 runs take about 10 CPU-minutes
(some 5 minutes of wall time with two workers on an idle 2-core machine).
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time
from concurrent.futures import ProcessPoolExecutor

import numpy as np


from benchmarks._report import emit, seed_summary

BUDGET = 10_000
SEEDS = (1, 2, 3, 4, 5)
EVAL_EPISODES = 10
HYPER = {"learning_rate": 1e-3, "buffer_size": 200_000, "learning_starts": 1000, "batch_size": 256,
         "tau": 0.005, "gamma": 0.98, "noise_sigma": 0.1, "hidden": (64, 64)}
WORLDS = {"pendulum_ddpg_return": "Pendulum-v1", "project_pendulum_ddpg_return": "worlds/Pendulum-v0"}
PEER = "stable-baselines3 DDPG"


def make_world(world: str):
    import gymnasium as gym

    if world == "worlds/Pendulum-v0":
        from worlds.pendulum import PendulumEnv

        return PendulumEnv(continuous=True, reset_mode="uniform")
    return gym.make(world)


def evaluate(act, world: str, seed: int, n: int = EVAL_EPISODES) -> float:
    """Mean undiscounted return of ``n`` episodes of the deterministic policy ``act(obs) -> action``."""
    env = make_world(world)
    returns = []
    for i in range(n):
        obs, _ = env.reset(seed=10_000 + seed if i == 0 else None)
        total, done = 0.0, False
        while not done:
            obs, r, term, trunc, _ = env.step(act(obs))
            total, done = total + float(r), term or trunc
        returns.append(total)
    return float(np.mean(returns))


def run(job: tuple[str, str, int, int]) -> tuple[str, str, int, float, float]:
    """``(impl, world, seed, mean evaluation return, training seconds)`` for one training run."""
    impl, world, seed, budget = job
    import torch

    torch.set_num_threads(1)
    env = make_world(world)
    start = time.perf_counter()
    if impl == "ours":
        from skills.ddpg import DDPG

        learner = DDPG(env, seed=seed, **HYPER).learn(env, total_steps=budget)
        act = lambda obs: learner.predict(obs, deterministic=True)[0]  # noqa: E731
    else:
        from stable_baselines3 import DDPG as PeerDDPG
        from stable_baselines3.common.noise import NormalActionNoise

        d = env.action_space.shape[0]
        h = {k: v for k, v in HYPER.items() if k not in ("noise_sigma", "hidden")}
        model = PeerDDPG("MlpPolicy", env, train_freq=1, gradient_steps=1, seed=seed, device="cpu", verbose=0,
                         action_noise=NormalActionNoise(np.zeros(d), HYPER["noise_sigma"] * np.ones(d)),
                         policy_kwargs={"net_arch": list(HYPER["hidden"])}, **h)
        model.learn(total_timesteps=budget)
        act = lambda obs: model.predict(obs, deterministic=True)[0]  # noqa: E731
    seconds = time.perf_counter() - start
    return impl, world, seed, evaluate(act, world, seed), seconds


def figures(budget: int = BUDGET, seeds: tuple[int, ...] = SEEDS, workers: int = 2) -> None:
    """Emit ``pendulum_ddpg_return`` and ``project_pendulum_ddpg_return`` (medians over ``seeds``)."""
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    jobs = [(impl, world, s, budget) for s in seeds for world in WORLDS.values() for impl in ("ours", "peer")]
    results = []
    with ProcessPoolExecutor(max_workers=workers) as pool:
        for result in pool.map(run, jobs):                   # one progress line per run on stderr
            results.append(result)
            print("run", *result, file=sys.stderr, flush=True)
    for figure, world in WORLDS.items():
        by = {impl: [r for r in results if r[0] == impl and r[1] == world] for impl in ("ours", "peer")}
        ours = statistics.median(r[3] for r in by["ours"])
        peer = statistics.median(r[3] for r in by["peer"])
        emit(figure, ours, "return", peer=PEER, peer_value=peer, ratio=ours / peer, world=world,
             budget_steps=budget, seeds=list(seeds), eval_episodes=EVAL_EPISODES,
             ours_per_seed=[round(r[3], 1) for r in by["ours"]], peer_per_seed=[round(r[3], 1) for r in by["peer"]],
             ours_train_s=round(sum(r[4] for r in by["ours"]), 1),
             peer_train_s=round(sum(r[4] for r in by["peer"]), 1),
             **seed_summary([r[3] for r in by["ours"]], [r[3] for r in by["peer"]]))


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--budget", type=int, default=BUDGET)
    parser.add_argument("--seeds", type=int, default=len(SEEDS))
    parser.add_argument("--workers", type=int, default=2)
    args = parser.parse_args()
    figures(args.budget, tuple(range(1, args.seeds + 1)), args.workers)
