"""Kitchen family: random choice vs a learned high level on hard tasks, and skill transfer to unseen tasks.

Runs :func:`benchmarks.experiments.kitchen_transfer.run` (skills trained once on the 3-block
kitchen; :data:`worlds.kitchen_tasks.HARD_TASKS`, never seen in training, learned at the high
level only by :class:`skillworks.tasks.kitchen.rank_posterior.RankPosterior`) and prints one JSON line per figure:

* ``kitchen_random_allowed_success``: a uniform choice among the allowed options, mean success over
  the hard tasks' episodes (goal ≤ 0.3), with its stratified-bootstrap interval;
* ``kitchen_hard_success``: held-out greedy success after the high-level budget, IQM over
  seeds × tasks with its 95 % stratified-bootstrap interval (:mod:`skillworks.stats`; goal ≥ 0.9);
* ``kitchen_transfer_episodes``: high-level episodes to 0.9 (first checkpoint after which the
  greedy success stays ≥ 0.9), IQM over tasks × seeds (censored runs at budget + 1); the peer, the
  hierarchy retrained from scratch per task, pays the skill training again: both sides' primitive
  steps are in the line (``steps_*``, ``peer_steps_*``);
* ``kitchen_flat_ppo_success``, ``kitchen_flat_sac_success``: flat stable-baselines3 learners on
  the first task(s), with both budgets in primitive steps as extra keys.
* ``fourrooms_anygoal_success`` (and ``continuous_discovered_success``), from
  ``benchmarks/_discovery_continuous.py``: the continuous four rooms with goals anywhere, the hallway
  skills trained once and the high level learned per goal, against flat learning at the same primitive
  steps (``--skip-fourrooms`` leaves them out).

The default run gives the flat learners reduced budgets (PPO 20 000, SAC 2 000 primitive steps,
one task, one seed): about 380 s of CPU, 4.5 min on 2 cores.  ``--full`` gives them 10× the
hierarchy pipeline's primitive steps (172 340 on the first task): PPO about 6 min and SAC about
75 min per seed (SAC trains one gradient step per environment step, ≈ 40 steps/s here).
"""

from __future__ import annotations

import argparse
import json
import os
from pathlib import Path

import numpy as np

from benchmarks._report import emit, seed_summary
from skillworks import stats
from benchmarks.experiments.kitchen_transfer import TransferConfig, run

ROOT = Path(__file__).resolve().parent.parent


def figures(cfg: TransferConfig, results: str | None = None) -> list[dict]:
    """Run the experiment and print the figure lines (module docstring); ``results`` names a JSON file for
    every run's record."""
    res = run(cfg)
    if results is not None:
        Path(results).write_text(json.dumps({k: v for k, v in res.items() if k != "config"}, default=str,
                                            indent=1) + "\n", encoding="utf-8")
    tasks, seeds, cap = cfg.tasks, cfg.seeds, cfg.episodes + 1
    names = [f"KitchenOrder-v0(n_dishes={n}, difficulty={d}, task_seed={s})" for n, d, s in tasks]
    by = {(r["k"], r["seed"]): r for r in res["runs"]}
    heldout = [[by[(k, s)]["heldout"] for k in range(len(tasks))] for s in range(seeds)]
    episodes = [[by[(k, s)]["episodes_to"] for k in range(len(tasks))] for s in range(seeds)]
    steps = [[by[(k, s)]["steps_to"] for k in range(len(tasks))] for s in range(seeds)]
    skill = res["skill_steps"]
    step_cap = skill + max(r["learn_steps"] for r in res["runs"]) + 1
    scratch = [[None if x is None else skill + x for x in row] for row in steps]
    lines = []
    outcomes = np.asarray(res["random"], dtype=float).T                     # (episodes, tasks)
    rnd = stats.interval(outcomes, stats.mean, reps=2000, seed=0)
    random_mean = round(rnd.point, 4)
    lines.append(emit("kitchen_random_allowed_success", random_mean,
                      f"fraction of {cfg.random_episodes} episodes per hard task cleared by a uniform choice among "
                      f"the allowed options, mean over the {len(tasks)} tasks (95% stratified bootstrap interval "
                      f"over the episodes of each task)", tasks=names,
                      per_task=[round(float(x), 4) for x in outcomes.mean(axis=0)], low=round(rnd.low, 4),
                      high=round(rnd.high, 4), goal="<= 0.3"))
    hard = stats.interval(np.asarray(heldout), stats.iqm, reps=2000, seed=0)
    lines.append(emit("kitchen_hard_success", round(hard.point, 4),
                      f"held-out greedy success ({cfg.heldout_episodes} episodes per run) after {cfg.episodes} "
                      f"high-level episodes of RankPosterior, IQM over {seeds} seeds x {len(tasks)} hard tasks",
                      peer="uniform choice among the allowed options", peer_value=random_mean,
                      iqm_low=round(hard.low, 4), iqm_high=round(hard.high, 4), goal=">= 0.9", tasks=names,
                      per_task=[round(float(np.mean([row[k] for row in heldout])), 4) for k in range(len(tasks))]))
    ours = seed_summary(episodes, cap=cap)
    step_summary = seed_summary(steps, scratch, higher_is_better=False, cap=step_cap, peer_cap=step_cap)
    lines.append(emit("kitchen_transfer_episodes", ours["iqm"],
                      f"high-level episodes to {cfg.threshold} greedy success (rule-model checkpoints after every "
                      f"episode; stays >= {cfg.threshold} to the budget of {cfg.episodes}; censored at {cap}), IQM "
                      f"over {len(tasks)} unseen tasks x {seeds} seeds; skills transferred, {skill} primitive "
                      f"steps of skill training paid once",
                      peer=f"hierarchy retrained from scratch per task: the same high-level episodes plus {skill} "
                           f"skill-training primitive steps per task (steps in peer_steps_*)",
                      peer_value=ours["iqm"], ratio=round(step_summary["iqm"] / step_summary["peer_iqm"], 4),
                      ratio_meaning="transfer / scratch primitive steps to 0.9 (IQM)",
                      iqm_low=ours["iqm_low"], iqm_high=ours["iqm_high"], n=ours["n"],
                      censored=sum(x is None for row in episodes for x in row),
                      steps_iqm=step_summary["iqm"], steps_iqm_low=step_summary["iqm_low"],
                      steps_iqm_high=step_summary["iqm_high"], peer_steps_iqm=step_summary["peer_iqm"],
                      peer_steps_iqm_low=step_summary["peer_iqm_low"],
                      peer_steps_iqm_high=step_summary["peer_iqm_high"],
                      per_task=[[by[(k, s)]["episodes_to"] for s in range(seeds)] for k in range(len(tasks))],
                      tasks=names))
    for algo in ("ppo", "sac"):
        runs = [r for r in res["flat"] if r["algo"] == algo]
        if not runs:
            continue
        k = 0
        mine = [r for r in runs if tuple(r["task"]) == tuple(tasks[k])]
        hier = float(np.mean([by[(k, s)]["heldout"] for s in range(seeds)]))
        value = float(np.mean([r["success"] for r in mine]))
        lines.append(emit(f"kitchen_flat_{algo}_success", round(value, 4),
                          f"deterministic success on {cfg.flat_eval_episodes} held-out episodes of {names[k]}, flat "
                          f"{algo.upper()} (stable-baselines3, dense shaping), mean of {len(mine)} seed(s)",
                          peer="transferred hierarchy (RankPosterior), held-out success", peer_value=round(hier, 4),
                          ratio=None if hier == 0 else round(value / hier, 4), task=names[k],
                          budget_steps=int(np.median([r["steps"] for r in mine])),
                          full_budget_steps=res["full_flat_steps"][k], hierarchy_steps=res["pipeline_steps"][k],
                          skill_steps=skill, reduced=not cfg.full))
    print(f"  {res['seconds']:.0f} s; skill gains loaded {res['library_loads']} time(s)", flush=True)
    return lines


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--seeds", type=int, default=TransferConfig.seeds)
    p.add_argument("--episodes", type=int, default=TransferConfig.episodes)
    p.add_argument("--heldout-episodes", type=int, default=TransferConfig.heldout_episodes)
    p.add_argument("--full", action="store_true", help="flat learners at 10x the hierarchy pipeline's steps")
    p.add_argument("--flat-seeds", type=int, default=TransferConfig.flat_seeds)
    p.add_argument("--workers", type=int, default=min(2, os.cpu_count() or 1))
    p.add_argument("--results", default=None, help="write every run's record to this JSON file")
    p.add_argument("--skip-fourrooms", action="store_true",
                   help="no continuous four-rooms figures (benchmarks/_discovery_continuous.py, about 4 min CPU)")
    a = p.parse_args(argv)
    figures(TransferConfig(seeds=a.seeds, episodes=a.episodes, heldout_episodes=a.heldout_episodes, full=a.full,
                           flat_seeds=a.flat_seeds, workers=a.workers), a.results)
    if not a.skip_fourrooms:
        from benchmarks._discovery_continuous import main as fourrooms

        fourrooms([])


if __name__ == "__main__":
    main()
