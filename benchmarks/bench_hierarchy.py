"""Hierarchy vs flat deep RL on the pymunk worlds: skills as options + a learned high level, beside flat PPO and SAC.

One function per task (``fourrooms`` here; ``kitchen`` from ``benchmarks/_kitchen_tasks.py``), each
printing a human-readable report and its JSON figure lines:

* ``fourrooms_success`` — continuous four rooms (random start, goal G1 = the east
  hallway, 500-step episodes): greedy success of SMDP Q-learning over the eight
  shipped DMP hallway options after 100 high-level episodes, median over seeds;
  peer: flat PPO on the primitive velocity actions of the same env, same sparse reward.
* ``fourrooms_flat_ppo_success`` and ``fourrooms_flat_sac_success`` — flat PPO (Schulman et al., 2017, "Proximal
  Policy Optimization Algorithms") and SAC (Haarnoja et al., 2018, "Soft Actor-Critic: Off-Policy Maximum
  Entropy Deep Reinforcement Learning with a Stochastic Actor"), stable-baselines3 ``MlpPolicy`` with default hyper-parameters
  (:func:`skillworks.baselines.flat_success`), greedy success over 30 episodes per seed, median over
  seeds, with the hierarchy as their peer.
* the kitchen's ``kitchen3_success``, ``kitchen3_flat_ppo_success`` and ``kitchen_hierarchy_flat_sac_success``
  (``benchmarks/_kitchen_tasks.py``).

**One budget rule for every task** (:func:`skillworks.baselines.flat_budget`).  The hierarchy's
primitive steps are its skill training (every ES rollout step, recorded with the shipped skills) plus
its high-level learning episodes (evaluation not counted).  With ``--full`` each flat learner gets
10× that whole pipeline (four rooms ≈ 1.15M steps per seed, kitchen ≈ 345k).  By default it gets 10×
the high-level steps alone — the skills counted as given, as the imitation-only four-room hierarchy
(DMPs fitted to planner demonstrations: no env step for its skills, success also 1.00) shows they can
be (four rooms ≈ 50k, kitchen ≈ 200k).  ``--flat-steps N`` fixes any budget (a smoke run); ``--algos ppo``
drops SAC, whose default hyper-parameters take one gradient step per env step (≈ 10–100 steps/s on one
core, against ≈ 80–550 for PPO; the low ends on two cores shared by many processes).  Every figure
line carries both budgets in primitive steps (``hierarchy_steps``, ``skill_steps``, ``high_level_steps``,
``flat_steps``, ``factor``, ``budget_rule``) and its per-seed scores summarised: the headline ``value`` is
the median over seeds; ``iqm`` [``iqm_low``, ``iqm_high``] are the interquartile mean and its 95 %
stratified bootstrap interval, beside the peer's and the probability of improvement
(``benchmarks/_report.py``'s ``seed_summary``; Agarwal et al., 2021, "Deep Reinforcement Learning at the
Edge of the Statistical Precipice").

Run ``python -m benchmarks.bench_hierarchy`` (``--seeds``, ``--flat-steps``, ``--full``, ``--algos``,
``--tasks``).  Each task function takes ``seeds``, ``flat_steps``, ``full``, ``algos`` and ``workers`` and
returns its JSON lines.
"""

from __future__ import annotations

import argparse
import functools
import os
import time

import numpy as np


from benchmarks._report import emit, per_seed, seed_summary
from skillworks.baselines import ALGOS, flat_budget, flat_seeds

NAMES = {"ppo": "PPO", "sac": "SAC"}


# ---------------------------------------------------------------- the four rooms
def fourrooms(seeds: int = 5, episodes: int = 100, eval_episodes: int = 100, flat_steps: int | None = None,
              full: bool = False, algos: tuple[str, ...] = ALGOS, flat_eval: int = 30, workers: int = 2,
              start: str = "random") -> list[dict]:
    """Hierarchy (shipped DMP skills + SMDP Q-learning) vs flat PPO and SAC on the continuous four rooms.

    ``start="corner"`` starts every episode in the paper's upper-left corner instead of a random cell;
    its figures are named ``fourrooms_corner_success``, ``fourrooms_corner_flat_ppo_success``, ....
    """
    from skillworks.tasks.hallway.skills import load_hallway_skills
    from skillworks.tasks.hallway.continuous import STARTS, ContinuousConfig, learn_and_evaluate, make_options
    from worlds.four_rooms import FourRoomsEnv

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
    from skillworks.tasks.hallway.skills import imitated_dmp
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
    high_level = int(np.median(hier["learn_steps"]))
    steps, keys = flat_budget(hier["skill_steps"], high_level, full, flat_steps)
    make_env = functools.partial(FourRoomsEnv, max_episode_steps=500, start=STARTS[start])
    ours = per_seed(hier["success"])
    flat = {}
    for algo in algos:
        t0 = time.perf_counter()
        runs = flat_seeds(make_env, algo, steps, list(range(seeds)), flat_eval, 100_000, workers=workers)
        flat[algo] = per_seed([r["success"] for r in runs])
        print(f"flat {NAMES[algo]}: {steps} primitive steps per seed ({keys['budget_rule']}; 10x the full pipeline "
              f"= {10 * hier['total']}); greedy success over {flat_eval} episodes per seed "
              f"{np.round(flat[algo]['per_seed'], 3).tolist()} (median {flat[algo]['median']:.3f}, IQM "
              f"{flat[algo]['iqm']:.3f} [{flat[algo]['iqm_low']:.3f}, {flat[algo]['iqm_high']:.3f}])  "
              f"[{time.perf_counter() - t0:.1f} s; training {np.mean([r['train_s'] for r in runs]):.0f} s per seed]")
    print(f"side by side: hierarchy {ours['median']:.3f} after {hier['total']} primitive steps | "
          + " | ".join(f"flat {NAMES[a]} {flat[a]['median']:.3f}" for a in algos) + f" after {steps} primitive steps"
          + f" | imitation-only hierarchy {np.median(imit_success):.3f} after {imit_total}")
    what = (f"after {episodes} high-level episodes; hierarchy = DMP hallway options (ES-trained) + SMDP "
            f"Q-learning, the imitation-only variant scoring {np.median(imit_success):.3f} after {imit_total} steps")
    peer = algos[0] if algos else None
    lines.append(emit(f"{tag}_success", ours["median"],
                      f"fraction of {eval_episodes} greedy episodes reaching the goal, median of {seeds} seeds, {what}",
                      f"flat {NAMES[peer]} (stable-baselines3)" if peer else None,
                      flat[peer]["median"] if peer else None,
                      ours["median"] / flat[peer]["median"] if peer and flat[peer]["median"] > 0 else None,
                      **keys, **seed_summary(hier["success"], flat[peer]["per_seed"] if peer else None)))
    for algo in algos:
        theirs = flat[algo]["median"]
        lines.append(emit(f"{tag}_flat_{algo}_success", theirs,
                          f"fraction of {flat_eval} greedy episodes reaching the goal, median of {seeds} seeds; flat "
                          f"{NAMES[algo]} (stable-baselines3 MlpPolicy, defaults), {steps} primitive steps per seed",
                          f"hierarchy, {what}", ours["median"], theirs / ours["median"] if ours["median"] > 0 else None,
                          **keys, **seed_summary(flat[algo]["per_seed"], hier["success"])))
    return lines


def kitchen(**kwargs) -> list[dict]:
    """The kitchen half (``benchmarks/_kitchen_tasks.py``): ``kitchen3_success``, ``kitchen3_flat_ppo_success``,
    ``kitchen_hierarchy_flat_sac_success``."""
    from benchmarks._kitchen_tasks import kitchen as run_kitchen

    return run_kitchen(**kwargs)


TASKS = {"fourrooms": fourrooms, "kitchen": kitchen}


def main(argv: list[str] | None = None) -> list[dict]:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--tasks", nargs="+", default=list(TASKS), choices=list(TASKS))
    p.add_argument("--seeds", type=int, default=5)
    p.add_argument("--flat-steps", "--ppo-steps", dest="flat_steps", type=int, default=None,
                   help="flat learners' primitive steps per seed (default: the budget rule of the docstring)")
    p.add_argument("--full", action="store_true",
                   help="flat budget = 10x the whole hierarchy pipeline (skill training + high level)")
    p.add_argument("--algos", nargs="+", default=list(ALGOS), choices=list(ALGOS), help="flat learners")
    p.add_argument("--start", default="random", choices=["random", "corner"],
                   help="four rooms: random starts (the README's figures) or the paper's corner")
    p.add_argument("--workers", type=int, default=min(2, os.cpu_count() or 1), help="processes for the flat seeds")
    args = p.parse_args(argv)
    t0 = time.perf_counter()
    lines = []
    for name in args.tasks:
        extra = {"start": args.start} if name == "fourrooms" else {}
        lines += TASKS[name](seeds=args.seeds, flat_steps=args.flat_steps, full=args.full, algos=tuple(args.algos),
                             workers=args.workers, **extra)
    print(f"total {time.perf_counter() - t0:.0f} s")
    return lines


if __name__ == "__main__":
    main()
