"""Kitchen half of ``bench_hierarchy``: the hierarchical agent vs flat PPO and SAC on the 3-block kitchen.

* **Hierarchical** (ours): the shipped ES-tuned kitchen skills (gripper: approach,
  grasp, carry, place per block) as options; SMDP Q-learning on the block-status
  abstraction for ``episodes`` high-level episodes per seed; then the greedy
  policy on ``eval_episodes`` fresh kitchens (random blocks).  Its primitive-step
  budget counts the skills' ES training (recorded when they were shipped) plus
  every primitive step of high-level learning (evaluation not counted).
* **Flat PPO and SAC** (stable-baselines3, ``MlpPolicy``, :func:`skillworks.baselines.flat_success`) on the
  primitive actions of the same world and observation, with the *dense* shaped reward of the world (the
  sparse one gives them nothing to climb), under the budget rule of ``bench_hierarchy``
  (:func:`skillworks.baselines.flat_budget`: 10× the high-level steps by default, 10× skill training +
  high level with ``--full``); evaluated deterministically on the same number of fresh kitchens.
  Success = every block in its target within the episode's ``max_episode_steps`` (the same limit for all).

:func:`kitchen_figures` prints the report and the JSON figure lines ``kitchen3_success``,
``kitchen3_flat_ppo_success`` and ``kitchen_hierarchy_flat_sac_success`` (median over seeds; both budgets,
the IQM and its 95 % stratified-bootstrap interval as extra keys) and draws
``docs/img/kitchen_hierarchy.png`` (fraction cleared against primitive steps, every agent).
``python -m benchmarks._kitchen_tasks --quick`` is a small smoke run; ``--results FILE`` saves every
per-seed curve and ``--from-results FILE`` reports and plots them again without running anything.
"""

from __future__ import annotations

import argparse
import functools
import json
import os
import time
from pathlib import Path

import numpy as np

from benchmarks._report import emit, per_seed, seed_summary
from skillworks.tasks.kitchen.options import kitchen_world
from skillworks.tasks.kitchen.skills import load_skills
from skillworks.tasks.kitchen.experiment import KitchenConfig, learn_high_level, training_info
from skillworks.baselines import ALGOS, flat_budget, flat_seeds
from skillworks.processes import pool_map

ROOT = Path(__file__).resolve().parent.parent

PLOT = ROOT / "docs" / "img" / "kitchen_hierarchy.png"
PPO_KWARGS = {"n_envs": 8, "n_steps": 256, "batch_size": 256}
"""Flat PPO on the kitchen: 8 envs, 256-step rollouts, batch 256 (the defaults otherwise)."""
FIGURES = {"ppo": "kitchen3_flat_ppo_success", "sac": "kitchen_hierarchy_flat_sac_success"}
COLORS = {"ppo": "C3", "sac": "C2"}


def _hier_seed(args: tuple[int, int, int, int, int, int]) -> dict:
    seed, episodes, eval_every, eval_episodes, max_episode_steps, n_blocks = args
    cfg = KitchenConfig(mode="grip", n_blocks=n_blocks, episodes=episodes, eval_every=eval_every,
                        eval_episodes=eval_episodes, max_episode_steps=max_episode_steps, seeds=1)
    skills = load_skills("grip", kitchen_world("grip", n_blocks, max_episode_steps))
    skill_steps = int(training_info("grip").get("skill_steps", 0))
    t = time.time()
    res = learn_high_level(cfg, skills, seed)
    cum = np.concatenate([[0], np.cumsum([r["steps"] for r in res["episodes"]])])
    run = {"x": [skill_steps + int(cum[e["episode"]]) for e in res["evals"]],
           "cleared": [e["cleared"] for e in res["evals"]], "episodes": [e["episode"] for e in res["evals"]],
           "steps": [e["steps"] for e in res["evals"]], "budget": skill_steps + res["learn_steps"],
           "seconds": time.time() - t}
    print(f"  hierarchical seed {seed}: cleared {run['cleared'][-1]:.2f} after {episodes} high-level episodes "
          f"(before learning {run['cleared'][0]:.2f}); budget {run['budget']} primitive steps "
          f"({skill_steps} skill training); {run['seconds']:.0f} s", flush=True)
    return run


def kitchen_hierarchical(seeds: int = 5, episodes: int = 100, eval_every: int = 25, eval_episodes: int = 50,
                         max_episode_steps: int = 300, n_blocks: int = 3, workers: int = 1) -> dict:
    """Per seed: the greedy evaluation curve and the primitive-step budget (module docstring)."""
    jobs = [(s, episodes, eval_every, eval_episodes, max_episode_steps, n_blocks) for s in range(seeds)]
    runs = pool_map(_hier_seed, jobs, workers)
    return {"runs": runs, "skill_steps": int(training_info("grip").get("skill_steps", 0)), "episodes": episodes,
            "eval_episodes": eval_episodes}


def kitchen_flat(algo: str, budget_steps: int, seeds: int = 5, eval_episodes: int = 50, checkpoints: int = 4,
                 max_episode_steps: int = 300, n_blocks: int = 3, workers: int = 1) -> dict:
    """Flat ``algo`` (:func:`skillworks.baselines.flat_success`) with ``budget_steps`` primitive steps per seed on the
    dense-reward kitchen; success at ``checkpoints`` evenly spaced points (the last on ``eval_episodes`` kitchens).

    PPO runs 8 envs with 256-step rollouts and batch 256 (the library's defaults otherwise); SAC its defaults."""
    make_env = functools.partial(kitchen_world, "grip", n_blocks, max_episode_steps, reward="dense")
    kwargs = PPO_KWARGS if algo == "ppo" else {}
    results = flat_seeds(make_env, algo, budget_steps, list(range(seeds)), eval_episodes, 10 ** 6,
                         workers=workers, checkpoints=checkpoints, **kwargs)
    runs = []
    for r in results:
        runs.append({"x": [c[0] for c in r["curve"]], "cleared": [c[1] for c in r["curve"]], "budget": r["steps"],
                     "seconds": r["train_s"]})
        print(f"  flat {algo.upper()} seed {r['seed']}: success {r['success']:.2f} after {r['steps']} primitive steps; "
              f"{r['train_s']:.0f} s training", flush=True)
    return {"runs": runs, "budget": budget_steps, "eval_episodes": eval_episodes}


def plot(hier: dict, flat: dict[str, dict], path: Path = PLOT) -> Path:
    """Fraction of evaluation kitchens cleared against primitive steps spent (log x), medians and ranges over seeds,
    for the hierarchy and every flat learner of ``flat`` (by algorithm)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import matplotlib.ticker

    fig, ax = plt.subplots(figsize=(6.4, 3.8), dpi=110)
    try:
        curves = [(hier["runs"], "options + SMDP Q-learning (ours)", "C0")]
        curves += [(f["runs"], f"flat {algo.upper()}, dense reward (stable-baselines3)", COLORS[algo])
                   for algo, f in flat.items()]
        for runs, label, color in curves:
            n = min(len(r["x"]) for r in runs)
            x = np.median([r["x"][:n] for r in runs], axis=0)
            y = np.array([r["cleared"][:n] for r in runs])
            ax.plot(x, np.median(y, axis=0), "o-", color=color, label=f"{label} (n={len(runs)})")
            ax.fill_between(x, y.min(axis=0), y.max(axis=0), color=color, alpha=0.2, linewidth=0)
        ax.axvline(hier["skill_steps"], color="0.6", linestyle=":", linewidth=1)
        ax.text(hier["skill_steps"], 0.5, " skill training", color="0.4", fontsize=8)
        ax.set_xscale("log")
        ticks = [1e4, 2e4, 5e4, 1e5, 2e5, 5e5, 1e6]
        ax.xaxis.set_major_locator(matplotlib.ticker.FixedLocator(ticks))
        ax.xaxis.set_major_formatter(matplotlib.ticker.FixedFormatter([f"{t / 1000:g}k" for t in ticks]))
        ax.xaxis.set_minor_formatter(matplotlib.ticker.NullFormatter())
        ax.set_xlim(0.8 * hier["skill_steps"], 1.3 * max(max(r["x"]) for f in flat.values() for r in f["runs"]))
        ax.set_ylim(-0.03, 1.03)
        ax.set_xlabel("primitive steps (skill training included)")
        ax.set_ylabel("fraction of kitchens cleared")
        ax.set_title("Kitchen, 3 blocks: hierarchy vs flat " + " and ".join(a.upper() for a in flat))
        ax.grid(True, alpha=0.3)
        ax.legend(frameon=False, fontsize=8, loc="center right")
        fig.tight_layout()
        path.parent.mkdir(parents=True, exist_ok=True)
        fig.savefig(path)
    finally:
        plt.close(fig)
    return path


def kitchen_figures(seeds: int = 5, episodes: int = 100, eval_episodes: int = 50, full: bool = False,
                    flat_steps: int | None = None, algos: tuple[str, ...] = ALGOS, n_flat_seeds: int | None = None,
                    max_episode_steps: int = 300, draw: bool = True, workers: int = 1,
                    results: str | Path | None = None) -> list[dict]:
    """Run the hierarchy and every flat learner of ``algos``, print the report and the figure lines; return the lines.

    The flat budget follows :func:`skillworks.baselines.flat_budget` (``full``: 10× skill training + high level;
    else 10× the high level; ``flat_steps`` overrides).  ``results`` names a JSON file for every per-seed curve
    (:func:`report` reads it back).
    """
    print(f"kitchen, 3 blocks, episodes of at most {max_episode_steps} primitive steps")
    hier = kitchen_hierarchical(seeds, episodes, max(1, episodes // 4), eval_episodes, max_episode_steps,
                                workers=workers)
    high_level = int(np.median([r["budget"] for r in hier["runs"]])) - hier["skill_steps"]
    steps, keys = flat_budget(hier["skill_steps"], high_level, full, flat_steps)
    flat = {algo: kitchen_flat(algo, steps, n_flat_seeds or seeds, eval_episodes, max_episode_steps=max_episode_steps,
                               workers=workers) for algo in algos}
    if results is not None:
        Path(results).write_text(json.dumps({"hierarchical": hier, "flat": flat, "budget": keys}, indent=1) + "\n",
                                 encoding="utf-8")
    return report(hier, flat, keys, draw)


def report(hier: dict, flat: dict[str, dict], keys: dict, draw: bool = True) -> list[dict]:
    """The summary, the plot and the figure lines of finished runs; ``keys`` (the budgets) go into every line."""
    seeds, episodes, eval_episodes = len(hier["runs"]), hier["episodes"], hier["eval_episodes"]
    ours = per_seed([r["cleared"][-1] for r in hier["runs"]])
    print(f"  hierarchical: {ours['median']:.2f} cleared (median of {seeds} seeds; IQM {ours['iqm']:.2f} "
          f"[{ours['iqm_low']:.2f}, {ours['iqm_high']:.2f}]) with {keys['hierarchy_steps']} primitive steps "
          f"({keys['skill_steps']} skill training + {keys['high_level_steps']} high level, {episodes} high-level "
          f"episodes)")
    theirs = {}
    for algo, f in flat.items():
        theirs[algo] = per_seed([r["cleared"][-1] for r in f["runs"]])
        print(f"  flat {algo.upper()}: {theirs[algo]['median']:.2f} cleared (median of {len(f['runs'])} seeds; IQM "
              f"{theirs[algo]['iqm']:.2f} [{theirs[algo]['iqm_low']:.2f}, {theirs[algo]['iqm_high']:.2f}]) with "
              f"{keys['flat_steps']} primitive steps ({keys['budget_rule']})")
    if draw:
        print(f"  plot: {plot(hier, flat)}")
    what = f"after {episodes} high-level episodes (options + SMDP Q-learning)"
    peer = next(iter(flat), None)
    p_med = theirs[peer]["median"] if peer else None
    lines = [emit("kitchen3_success", ours["median"],
                  f"fraction of {eval_episodes} greedy episodes clearing the kitchen, median of {seeds} seeds, {what}",
                  f"flat {peer.upper()} (stable-baselines3, dense reward)" if peer else None, p_med,
                  ours["median"] / p_med if p_med else None, **keys,
                  **seed_summary(ours["per_seed"], theirs[peer]["per_seed"] if peer else None))]
    for algo, f in flat.items():
        value = theirs[algo]["median"]
        lines.append(emit(FIGURES[algo], value,
                          f"fraction of {f['eval_episodes']} deterministic episodes clearing the kitchen, median of "
                          f"{len(f['runs'])} seeds; flat {algo.upper()} (stable-baselines3, dense reward), "
                          f"{keys['flat_steps']} primitive steps per seed", f"hierarchy, {what}", ours["median"],
                          value / ours["median"] if ours["median"] else None, **keys,
                          **seed_summary(theirs[algo]["per_seed"], ours["per_seed"])))
    return lines


def kitchen(seeds: int = 5, flat_steps: int | None = None, full: bool = False, algos: tuple[str, ...] = ALGOS,
            workers: int = 1) -> list[dict]:
    """The ``bench_hierarchy`` task: 100 high-level episodes per seed, then the flat learners under the budget rule.

    The plot is drawn only under the rule: a run with ``flat_steps`` fixed leaves ``docs/img`` alone."""
    return kitchen_figures(seeds, full=full, flat_steps=flat_steps, algos=algos, workers=workers,
                           draw=flat_steps is None)


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--seeds", type=int, default=5)
    p.add_argument("--flat-seeds", type=int, default=None)
    p.add_argument("--episodes", type=int, default=100)
    p.add_argument("--eval-episodes", type=int, default=50)
    p.add_argument("--full", action="store_true", help="flat budget = 10x (skill training + high level)")
    p.add_argument("--flat-steps", type=int, default=None, help="flat steps per seed (overrides the budget rule)")
    p.add_argument("--algos", nargs="+", default=list(ALGOS), choices=list(ALGOS))
    p.add_argument("--workers", type=int, default=min(2, os.cpu_count() or 1), help="processes for the seeds")
    p.add_argument("--results", default=None, help="write every per-seed curve to this JSON file")
    p.add_argument("--from-results", default=None, help="report (and plot) the runs saved by --results; run nothing")
    p.add_argument("--quick", action="store_true", help="smoke run: 2 seeds, 8 episodes, 5 evaluations, 4096 flat "
                                                         "steps, no plot")
    a = p.parse_args(argv)
    if a.from_results:
        saved = json.loads(Path(a.from_results).read_text(encoding="utf-8"))
        report(saved["hierarchical"], saved["flat"], saved["budget"])
    elif a.quick:
        kitchen_figures(2, 8, 5, flat_steps=4096, algos=tuple(a.algos), draw=False, workers=a.workers)
    else:
        kitchen_figures(a.seeds, a.episodes, a.eval_episodes, a.full, a.flat_steps, tuple(a.algos), a.flat_seeds,
                        workers=a.workers, results=a.results, draw=a.flat_steps is None)


if __name__ == "__main__":
    main()
