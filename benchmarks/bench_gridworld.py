"""Gridworld benchmark: random-step throughput, side by side with simpleenvs.

Figures, each measured in this one run (CPU time of this process, so other load on a shared
machine slows both sides alike rather than whichever runs while it peaks):

* ``grid_steps_per_s`` — :class:`worlds.grid.GridWorld` (four rooms, slip 1/3, goal G1),
  pre-sampled random actions as Python ints, ``reset()`` when an episode ends; median of
  ``REPEATS`` × ``STEPS`` steps.  Peer: ``simpleenvs.envs.discrete_rooms.FourRooms`` driven the
  same way (old 4-tuple ``step``, its deterministic moves).  Ratio = ours / peer.
* ``grid_batched_steps_per_s`` — :class:`worlds.grid.BatchedGridWorld` with ``N_ENVS`` copies
  (automatic reset), pre-sampled action arrays; env-steps per second, median of ``REPEATS``.
  Peer: the same simpleenvs single-env figure (it has no batched env).  Ratio = ours / peer.
* ``smdp_q_g1_episodes`` — SMDP Q-learning over the eight hallway options, goal G1,
  deterministic moves, ε = 0.1, α = 1/8: the median over ``Q_SEEDS`` seeds of the episodes
  until the greedy policy's exact expected steps from the start are ≤ 1.1 × the optimal
  expected steps (:func:`skillworks.tasks.hallway.experiment.episodes_to_near_optimal`).  Peer: simpleoptions'
  median of 3 episodes as recorded on this kind of machine (not re-run here).  Ratio = ours / peer.
* ``hallway_replication_seconds`` — wall time of the learning runs of the hallway replication
  (SMDP Q-learning, goals G1 and G2 × option sets A, H, A+H × 30 seeds × 1000 episodes) on the
  vectorised path (:func:`skillworks.tasks.hallway.experiment.learning_runs`, all 180 runs at once in one
  process).  Peer: the per-seed path, the same 180 runs of
  :func:`~skillworks.tasks.hallway.experiment.learning_run` on 2 worker processes, run right after it in
  this process.  Ratio = ours / peer.  Extra keys: both CPU times (this process and its waited-for
  workers, ``os.times``: on a loaded machine the honest comparison), whether every run's steps per
  episode are identical on both paths, and ``full_run_s``, the wall time of ``skillworks hallway`` on
  its defaults (planning, metrics, plots; now vectorised).
* ``hallway_vectorised_speedup`` — per-seed seconds / vectorised seconds of the same two
  measurements (wall), with the CPU-time ratio beside it.  Peer value: the per-seed seconds.

The two runs alternate (ours, peer, ours, peer, …) so both see the same machine load.
Add further figures as one function each and call them from :func:`main`.

Usage: ``python -m benchmarks.bench_gridworld`` (every figure) or ``python -m benchmarks.bench_gridworld
hallway`` (the two hallway figures only).
"""

from __future__ import annotations

import os
import sys
import time
from collections.abc import Callable
from importlib.metadata import version

os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")  # simpleenvs imports pygame

import gymnasium as gym
import numpy as np

from benchmarks._report import emit

import worlds  # noqa: F401  (registers worlds/GridFourRooms-v0)
from worlds.grid import BatchedGridWorld, GridWorld

STEPS = 200_000
REPEATS = 3
N_ENVS = 16_384
BATCHED_STEPS = 100
PEER = "simpleenvs"


def _rate(run: Callable[[], int]) -> float:
    """Steps per CPU-second of one call of ``run`` (which returns the number of steps it took)."""
    t0 = time.process_time()
    n = run()
    return n / (time.process_time() - t0)


def _ours_single(actions: list[int], make: bool = False) -> Callable[[], int]:
    """Our single env, bare or (``make``) as ``gymnasium.make`` returns it (with its checking wrappers)."""
    env = gym.make("worlds/GridFourRooms-v0") if make else GridWorld()
    env.reset(seed=0)

    def run() -> int:
        step, reset = env.step, env.reset
        for a in actions:
            _, _, terminated, truncated, _ = step(a)
            if terminated or truncated:
                reset()
        return len(actions)

    return run


def _peer_single(actions: list[int]) -> Callable[[], int] | None:
    try:
        from simpleenvs.envs.discrete_rooms import FourRooms
    except ImportError:
        return None
    env = FourRooms()
    env.reset()

    def run() -> int:
        step, reset = env.step, env.reset
        for a in actions:
            _, _, terminal, _ = step(a)
            if terminal:
                reset()
        return len(actions)

    return run


def _ours_batched(n_envs: int, steps: int) -> Callable[[], int]:
    env = BatchedGridWorld(n_envs)
    env.reset(seed=0)
    actions = np.random.default_rng(1).integers(0, 4, (16, n_envs))

    def run() -> int:
        step = env.step
        for i in range(steps):
            step(actions[i % 16])
        return steps * n_envs

    return run


def measure(runs: dict[str, Callable[[], int] | None], repeats: int = REPEATS) -> dict[str, float | None]:
    """Median steps/s of each run, the runs alternating within each repeat."""
    rates: dict[str, list[float]] = {name: [] for name, run in runs.items() if run is not None}
    for _ in range(repeats):
        for name in rates:
            rates[name].append(_rate(runs[name]))
    return {name: (float(np.median(rates[name])) if name in rates else None) for name in runs}


def grid_steps_per_s(peer_run: Callable[[], int] | None, actions: list[int]) -> dict[str, float | None]:
    """Figure ``grid_steps_per_s``: single-env random steps/s, ours vs simpleenvs."""
    rates = measure({"ours": _ours_single(actions), "make": _ours_single(actions, make=True), "peer": peer_run})
    ours, peer = rates["ours"], rates["peer"]
    print(f"single env, {len(actions):,} random steps, median of {REPEATS} (CPU time):")
    print(f"  worlds.grid.GridWorld       {ours / 1e6:8.2f} M steps/s")
    print(f"    via gymnasium.make        {rates['make'] / 1e6:8.2f} M steps/s   (order/env-checker wrappers)")
    if peer is not None:
        print(f"  simpleenvs FourRooms        {peer / 1e6:8.2f} M steps/s   ratio ours/peer {ours / peer:.2f}"
              f"   (simpleenvs {version('simpleenvs')}, simpleoptions {version('simpleoptions')})")
    emit("grid_steps_per_s", ours, "steps/s", PEER, peer, None if peer is None else ours / peer)
    return rates


def grid_batched_steps_per_s(peer: float | None) -> float:
    """Figure ``grid_batched_steps_per_s``: batched env-steps/s vs simpleenvs' single-env rate."""
    print(f"batched env, {BATCHED_STEPS} steps of n_envs copies, median of {REPEATS} (CPU time):")
    rates = {}
    for n in (4096, N_ENVS, 65_536):
        rates[n] = measure({"ours": _ours_batched(n, BATCHED_STEPS)})["ours"]
        ratio = "" if peer is None else f"   ratio ours/peer {rates[n] / peer:6.1f}"
        print(f"  BatchedGridWorld n={n:<6d}   {rates[n] / 1e6:8.1f} M steps/s{ratio}")
    ours = rates[N_ENVS]
    emit("grid_batched_steps_per_s", ours, "steps/s", PEER, peer, None if peer is None else ours / peer)
    return ours


Q_SEEDS = 30
SIMPLEOPTIONS_EPISODES = 3.0


def smdp_q_g1_episodes(seeds: int = Q_SEEDS) -> float:
    """Figure ``smdp_q_g1_episodes``: median episodes to a near-optimal greedy policy (G1, deterministic)."""
    from skillworks.tasks.hallway.experiment import episodes_to_near_optimal

    episodes = [episodes_to_near_optimal(seed) for seed in range(seeds)]
    never = sum(e is None for e in episodes)
    median = float(np.median([np.inf if e is None else e for e in episodes]))
    print(f"SMDP Q-learning with hallway options, G1, deterministic moves, {seeds} seeds:")
    print(f"  episodes to a greedy policy within 1.1x of the optimal expected steps: median {median:g}"
          f" (quartiles {np.percentile([np.inf if e is None else e for e in episodes], [25, 75]).tolist()},"
          f" {never} seeds not within 200 episodes); simpleoptions (recorded) {SIMPLEOPTIONS_EPISODES:g}")
    emit("smdp_q_g1_episodes", median, "episodes", "simpleoptions (recorded)", SIMPLEOPTIONS_EPISODES,
         median / SIMPLEOPTIONS_EPISODES)
    return median


def _cpu_seconds() -> float:
    """CPU seconds of this process and of its children that have been waited for."""
    t = os.times()
    return t.user + t.system + t.children_user + t.children_system


def _per_seed_run(job: tuple[str, str, int]) -> np.ndarray:
    """One run of the per-seed path (a worker's job)."""
    from skillworks.tasks.hallway.experiment import HallwayConfig, learning_run

    return learning_run(HallwayConfig(), *job)


def hallway_replication_seconds(workers: int = 2) -> tuple[float, float]:
    """Figures ``hallway_replication_seconds`` and ``hallway_vectorised_speedup``: the 180 learning runs of the
    replication, vectorised and per seed, side by side; returns both wall times."""
    import tempfile

    from skillworks.tasks.hallway.experiment import HallwayConfig, learning_runs, run
    from skillworks.processes import pool_map

    config = HallwayConfig()
    jobs = [(g, o, config.seed + i) for g in config.goals for o in config.option_sets for i in range(config.seeds)]
    cpu0, t0 = _cpu_seconds(), time.perf_counter()
    vectorised = learning_runs(config, jobs)
    ours, ours_cpu = time.perf_counter() - t0, _cpu_seconds() - cpu0
    cpu0, t0 = _cpu_seconds(), time.perf_counter()
    per_seed = pool_map(_per_seed_run, jobs, workers)
    peer, peer_cpu = time.perf_counter() - t0, _cpu_seconds() - cpu0
    identical = all(np.array_equal(a, b) for a, b in zip(vectorised, per_seed))
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        run(HallwayConfig(), tmp, progress=False)
        full = time.perf_counter() - t0
    print(f"hallway replication, SMDP Q-learning, {len(jobs)} runs x {config.episodes} episodes:")
    print(f"  vectorised (1 process)        {ours:6.1f} s wall  {ours_cpu:6.1f} s CPU")
    print(f"  per-seed ({workers} workers)         {peer:6.1f} s wall  {peer_cpu:6.1f} s CPU"
          f"   speedup {peer / ours:.1f}x wall, {peer_cpu / ours_cpu:.1f}x CPU; identical steps: {identical}")
    print(f"  skillworks hallway on its defaults (planning, metrics, plots): {full:.1f} s")
    emit("hallway_replication_seconds", ours, "s", "per-seed path", peer, ours / peer, cpu_s=ours_cpu,
         peer_cpu_s=peer_cpu, identical=identical, runs=len(jobs), full_run_s=full)
    emit("hallway_vectorised_speedup", peer / ours, "x", "per-seed path", peer, None, cpu_speedup=peer_cpu / ours_cpu,
         vectorised_s=ours, identical=identical)
    return ours, peer


def main() -> None:
    if sys.argv[1:] == ["hallway"]:
        hallway_replication_seconds()
        return
    actions = np.random.default_rng(0).integers(0, 4, STEPS).tolist()
    peer_run = _peer_single(actions)
    if peer_run is None:
        print("simpleenvs is not installed (pip install 'skillworks[bench]'): no peer figures")
    single = grid_steps_per_s(peer_run, actions)
    grid_batched_steps_per_s(single["peer"])
    smdp_q_g1_episodes()
    hallway_replication_seconds()


if __name__ == "__main__":
    main()
