"""Hierarchy vs flat deep RL on the pymunk worlds: skills as options + a learned high level, beside flat PPO.

One function per task (``fourrooms`` here; ``kitchen`` from ``benchmarks/_kitchen_tasks.py``), each
printing a human-readable report and its JSON figure lines:

* ``fourrooms_success`` — continuous four rooms (random start, goal G1 = the east
  hallway, 500-step episodes): greedy success of SMDP Q-learning over the eight
  shipped DMP hallway options after 100 high-level episodes, median over seeds;
  peer: flat PPO (stable-baselines3, ``MlpPolicy``, default hyper-parameters) on
  the primitive velocity actions of the same env, same sparse reward.
* ``fourrooms_flat_ppo_success`` — the same PPO figure with the hierarchy as its peer.

The hierarchical agent's primitive steps are its skill training (every ES rollout
step, from ``skills/trained/four_rooms/dmp.json``) plus its high-level learning
episodes (≈ 96k + 5k).  The fair PPO budget is 10× that (≈ 1M steps per seed);
it is run with ``--full``.  By default PPO gets 10× the steps of the
*imitation-only* hierarchy (DMPs fitted to planner demonstrations — no env step,
no ES — and SMDP Q-learning; ≈ 5k steps, so ≈ 50k for PPO), reported beside it:
for that variant the default comparison is the fair one; the full pipeline's
fair budget would take ≈ 30 min per seed at the ≈ 550 PPO steps/s of two shared
cores (``--ppo-steps N`` sets any budget).  Both budgets are printed and
written into the JSON lines (``budget_steps=`` in the ``unit``/``peer`` fields;
``emit`` takes no extra keys).

Run ``python benchmarks/bench_hierarchy.py`` (``--seeds``, ``--ppo-steps``, ``--full``, ``--tasks``).
Each task function takes ``seeds``, ``ppo_steps``, ``full`` and ``workers`` and returns its JSON lines.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from benchmarks._report import emit  # noqa: E402
from skillworks.processes import process_pool  # noqa: E402


# ---------------------------------------------------------------- flat PPO
def _ppo_run(args: tuple) -> dict:
    """Train PPO on the four rooms for ``steps`` primitive steps; greedy success over ``n_eval`` episodes."""
    seed, steps, n_eval, max_episode_steps, start = args
    import torch
    from stable_baselines3 import PPO

    from worlds.four_rooms import FourRoomsEnv

    torch.set_num_threads(1)
    t0 = time.perf_counter()
    env = FourRoomsEnv(max_episode_steps=max_episode_steps, start=start)
    model = PPO("MlpPolicy", env, seed=seed, device="cpu", verbose=0)
    model.learn(steps)
    train_s = time.perf_counter() - t0
    envs = [FourRoomsEnv(max_episode_steps=max_episode_steps, start=start) for _ in range(n_eval)]
    obs = np.stack([e.reset(seed=100_000 + seed * 1000 + i)[0] for i, e in enumerate(envs)])
    live = np.ones(n_eval, bool)
    wins = np.zeros(n_eval, bool)
    while live.any():                      # all evaluation episodes at once: one forward pass per step
        actions, _ = model.predict(obs, deterministic=True)
        for i in np.flatnonzero(live):
            obs[i], r, term, trunc, _ = envs[i].step(actions[i])
            if term or trunc:
                live[i] = False
                wins[i] = term
    return {"seed": seed, "success": float(wins.mean()), "steps": steps, "train_s": train_s}


def flat_ppo(seeds: list[int], steps: int, n_eval: int, max_episode_steps: int, workers: int,
             start=None) -> list[dict]:
    jobs = [(s, steps, n_eval, max_episode_steps, start) for s in seeds]
    if workers > 1:
        with process_pool(workers) as pool:  # workers end with this process (skillworks.processes)
            return list(pool.map(_ppo_run, jobs))
    return [_ppo_run(j) for j in jobs]


# ---------------------------------------------------------------- the four rooms
def fourrooms(seeds: int = 5, episodes: int = 100, eval_episodes: int = 100, ppo_steps: int | None = None,
              full: bool = False, ppo_eval: int = 30, workers: int = 2, start: str = "random") -> list[dict]:
    """Hierarchy (shipped DMP skills + SMDP Q-learning) vs flat PPO on the continuous four rooms.

    ``start="corner"`` starts every episode in the paper's upper-left corner instead of a random cell;
    its figures are named ``fourrooms_corner_success`` and ``fourrooms_corner_flat_ppo_success``.
    """
    from skills.hallway import load_hallway_skills
    from skillworks.experiments.hallway_continuous import STARTS, ContinuousConfig, learn_and_evaluate, make_options

    lines = []
    tag = "fourrooms" if start == "random" else f"fourrooms_{start}"
    print(f"== continuous four rooms (pymunk), goal G1, {start} starts ==")
    per_kind = {}
    for kind in ("dmp", "stable_linear"):
        skills, meta = load_hallway_skills(kind)
        config = ContinuousConfig(skills=kind, episodes=episodes, eval_episodes=eval_episodes, seeds=seeds,
                                  start=start)
        options = make_options(skills, time_limit=config.time_limit)
        t0 = time.perf_counter()
        runs = [learn_and_evaluate("smdp_q", config, options, seed) for seed in range(seeds)]
        success = np.array([r["eval_success"] for r in runs])
        learn_steps = np.array([r["learning_steps"] for r in runs])
        total = int(meta["training_steps"] + np.median(learn_steps))
        per_kind[kind] = {"success": success, "total": total, "skill_steps": int(meta["training_steps"]),
                          "learn_steps": learn_steps}
        held = [s["heldout_success"] for s in meta["skills"]]
        print(f"{kind:>13} skills: held-out success per skill {np.round(held, 3).tolist()}")
        print(f"{'':>13} SMDP-Q, {episodes} episodes: greedy success per seed {success.round(3).tolist()} "
              f"(median {np.median(success):.3f}); steps: skills {meta['training_steps']} + high level "
              f"{int(np.median(learn_steps))} (median) = {total}  [{time.perf_counter() - t0:.1f} s]")
    # imitation only: DMPs fitted to planner demonstrations (no env step), no ES refinement
    from options.regions import hallway_regions
    from skills.hallway import imitated_dmp
    from worlds.layouts import FOUR_ROOMS

    rng = np.random.default_rng(0)
    imitated = [imitated_dmp(FOUR_ROOMS, room, target, rng) for room, target, _, _ in hallway_regions(FOUR_ROOMS)]
    config = ContinuousConfig(episodes=episodes, eval_episodes=eval_episodes, seeds=seeds, start=start)
    runs = [learn_and_evaluate("smdp_q", config, make_options(imitated), seed) for seed in range(seeds)]
    imit_success = np.array([r["eval_success"] for r in runs])
    imit_total = int(np.median([r["learning_steps"] for r in runs]))
    print(f"{'imitated dmp':>13} (no ES, 0 skill-training steps) SMDP-Q: greedy success per seed "
          f"{imit_success.round(3).tolist()} (median {np.median(imit_success):.3f}); steps {imit_total}; "
          f"10x = {10 * imit_total}")
    hier = per_kind["dmp"]
    fair = 10 * hier["total"]
    budget = fair if full else (10 * imit_total if ppo_steps is None else min(fair, ppo_steps))
    t0 = time.perf_counter()
    ppo = flat_ppo(list(range(seeds)), budget, ppo_eval, 500, workers, STARTS[start])
    ppo_success = np.array([r["success"] for r in ppo])
    print(f"flat PPO: {budget} primitive steps per seed (fair budget 10× = {fair}"
          f"{'' if budget == fair else ', not run: pass --full'}); greedy success over {ppo_eval} episodes per seed "
          f"{ppo_success.round(3).tolist()} (median {np.median(ppo_success):.3f})  [{time.perf_counter() - t0:.1f} s; "
          f"training {np.mean([r['train_s'] for r in ppo]):.0f} s per seed]")
    ours, theirs = float(np.median(hier["success"])), float(np.median(ppo_success))
    print(f"side by side: hierarchy {ours:.3f} after {hier['total']} primitive steps | "
          f"flat PPO {theirs:.3f} after {budget} primitive steps")
    if budget >= 10 * imit_total:
        print(f"  PPO's {budget} steps are ≥ 10× the {imit_total} steps of the imitation-only hierarchy "
              f"(success {np.median(imit_success):.3f}): the fair comparison for that variant")
    lines.append(emit(f"{tag}_success", ours,
                      f"fraction of {eval_episodes} greedy episodes reaching the goal, median of {seeds} seeds, "
                      f"after {episodes} high-level episodes; budget_steps={hier['total']} "
                      f"(skill training {hier['skill_steps']} + high level {int(np.median(hier['learn_steps']))})",
                      f"flat PPO (stable-baselines3), budget_steps={budget} (10x of the full pipeline = {fair}; "
                      f"10x of the imitation-only hierarchy = {10 * imit_total})", theirs,
                      ours / theirs if theirs > 0 else None, budget_steps=hier["total"], peer_budget_steps=budget))
    lines.append(emit(f"{tag}_flat_ppo_success", theirs,
                      f"fraction of {ppo_eval} greedy episodes reaching the goal, median of {seeds} seeds; "
                      f"budget_steps={budget} (10x of the full pipeline = {fair}; 10x of the imitation-only "
                      f"hierarchy = {10 * imit_total}, whose success is {np.median(imit_success):.3f})",
                      f"hierarchy (DMP hallway options + SMDP Q-learning), budget_steps={hier['total']}", ours,
                      theirs / ours if ours > 0 else None, budget_steps=budget, peer_budget_steps=hier["total"]))
    return lines


def kitchen(**kwargs) -> list[dict]:
    """The kitchen half (``benchmarks/_kitchen_tasks.py``): ``kitchen3_success``, ``kitchen3_flat_ppo_success``."""
    from benchmarks._kitchen_tasks import kitchen as run_kitchen

    return run_kitchen(**kwargs)


TASKS = {"fourrooms": fourrooms, "kitchen": kitchen}


def main(argv: list[str] | None = None) -> list[dict]:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--tasks", nargs="+", default=list(TASKS), choices=list(TASKS))
    p.add_argument("--seeds", type=int, default=5)
    p.add_argument("--ppo-steps", type=int, default=None,
                   help="PPO primitive steps per seed (default: each task's own; four rooms: 10× the "
                        "imitation-only hierarchy's steps)")
    p.add_argument("--full", action="store_true", help="give PPO the fair budget: 10× the hierarchy's steps")
    p.add_argument("--start", default="random", choices=["random", "corner"],
                   help="four rooms: random starts (the README's figures) or the paper's corner")
    p.add_argument("--workers", type=int, default=min(2, os.cpu_count() or 1), help="processes for PPO seeds")
    args = p.parse_args(argv)
    t0 = time.perf_counter()
    lines = []
    for name in args.tasks:
        extra = {"start": args.start} if name == "fourrooms" else {}
        lines += TASKS[name](seeds=args.seeds, ppo_steps=args.ppo_steps, full=args.full, workers=args.workers,
                             **extra)
    print(f"total {time.perf_counter() - t0:.0f} s")
    return lines


if __name__ == "__main__":
    main()
