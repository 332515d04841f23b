"""Options discovered from random driving in the continuous four rooms, against the hand-designed hallway skills.

:mod:`benchmarks.experiments.discovery_continuous`: 20 000 steps of smooth random commands build the
sampled cell graph; betweenness on it gives the subgoals (moved to their doorways); one model-based
skill per (subgoal, region) is trained (a linear drive model fitted to the samples, MPC along the
shortest path on the sampled graph, checked from 10 starts each; every step counted) plus a goal
skill that reads its goal from the observation.  For 12 goals (the 4 hallways, one corner per room and
4 seeded room cells) × ``SEEDS`` seeds, SMDP Q-learning over the cell abstraction learns 40 episodes
from random starts, then 20 greedy episodes are scored.

* ``continuous_discovered_success`` — mean greedy success of the discovered hierarchy over goals × seeds;
  peer: the shipped DMP hallway skills (imitated, CEM-refined: their recorded training steps) with the
  same goal skill; ratio = discovered / hand-designed.  ``train_steps`` (sampling + skill checks) and
  ``peer_train_steps``; ``iqm``/``iqm_low``/``iqm_high`` (and ``peer_…``): IQM with its 95 % stratified
  bootstrap interval over seeds within goals.
* ``fourrooms_anygoal_success`` — the hand-designed hierarchy's mean greedy success (skills trained
  once, the high level learned per goal); peer: Q-learning over the cell abstraction with four compass
  drives held 5 steps, given the hierarchy's high-level steps plus its skills' training steps shared
  out over the goal-seeds (``budget_steps`` and ``peer_budget_steps``, medians per goal-seed).
  ``flat_full_budget_success``: the same flat learner given the high-level steps plus *all* 110 040
  skill-training steps (first seed of each goal; ``flat_full_budget_steps``, median).
  ``eval_steps`` / ``peer_eval_steps``: mean primitive steps of the greedy episodes.

``python -m benchmarks._discovery_continuous`` (about 4.5 min of CPU; ``--full`` for 10 seeds).
"""

from __future__ import annotations

import argparse
import time

import numpy as np


from benchmarks._report import emit, seed_summary
from benchmarks.experiments.discovery_continuous import DiscoveryContinuousConfig, run

SEEDS, FULL_SEEDS = 3, 10


def _table(rows: list[dict], n_goals: int, seeds: int, key: str = "success") -> list[list[float]]:
    """Per-goal-seed values as ``(seeds, goals)`` (rows are goal-major)."""
    return np.array([r[key] for r in rows], float).reshape(n_goals, seeds).T.tolist()


def _mean(rows: list[dict], key: str) -> float:
    return round(float(np.mean([r[key] for r in rows])), 4)


def main(argv: list[str] | None = None) -> dict:
    """Run the experiment and emit both figures."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--full", action="store_true", help=f"{FULL_SEEDS} seeds per goal instead of {SEEDS}")
    parser.add_argument("--seeds", type=int, default=None, help="seeds per goal (overrides --full)")
    args = parser.parse_args(argv)
    seeds = args.seeds or (FULL_SEEDS if args.full else SEEDS)
    config = DiscoveryContinuousConfig(seeds=seeds)
    t = time.process_time()
    out = run(config)
    cpu = round(time.process_time() - t, 1)
    res, n_goals = out["results"], len(out["goals"])
    mine, hand, flat = (_table(res[h], n_goals, seeds) for h in ("discovered", "hand_designed", "flat"))
    value, peer = float(np.mean(mine)), float(np.mean(hand))
    common = dict(goals=out["goals"], seeds=seeds, goal_seeds=n_goals * seeds, episodes=config.episodes,
                  eval_episodes=config.eval_episodes, cpu_s=cpu)
    first = emit("continuous_discovered_success", value, "greedy success",
                 "shipped DMP hallway skills (imitated + CEM) + the same goal skill", peer,
                 value / peer if peer else None, train_steps=out["train_steps"],
                 peer_train_steps=out["peer_train_steps"], sample_steps=out["sample_steps"],
                 eval_steps=_mean(res["discovered"], "eval_steps"),
                 peer_eval_steps=_mean(res["hand_designed"], "eval_steps"),
                 learning_steps=int(np.median([r["learning_steps"] for r in res["discovered"]])),
                 subgoals=out["subgoals"], bottlenecks=out["bottlenecks"], graph_edges=out["graph_edges"],
                 skill_heldout_success=[s["heldout_success"] for s in out["skills"]],
                 per_goal=np.mean(mine, axis=0).round(3).tolist(),
                 peer_per_goal=np.mean(hand, axis=0).round(3).tolist(),
                 **seed_summary(mine, hand), **common)
    flat_value = float(np.mean(flat))
    budgets = [r["learning_steps"] for r in res["hand_designed"]]
    second = emit("fourrooms_anygoal_success", peer, "greedy success",
                  "flat Q-learning over cells, 4 compass drives held 5 steps, same primitive-step budget",
                  flat_value, peer / flat_value if flat_value else None,
                  budget_steps=int(np.median(budgets)), skill_train_steps=out["peer_train_steps"],
                  peer_budget_steps=int(np.median([r["budget_steps"] for r in res["flat"]])),
                  flat_full_budget_success=_mean(res["flat_full"], "success"),
                  flat_full_budget_steps=int(np.median([r["budget_steps"] for r in res["flat_full"]])),
                  flat_full_n=len(res["flat_full"]), eval_steps=_mean(res["hand_designed"], "eval_steps"),
                  peer_eval_steps=_mean(res["flat"], "eval_steps"),
                  per_goal=np.mean(hand, axis=0).round(3).tolist(),
                  peer_per_goal=np.mean(flat, axis=0).round(3).tolist(),
                  **seed_summary(hand, flat), **common)
    return {"continuous_discovered_success": first, "fourrooms_anygoal_success": second}


if __name__ == "__main__":
    main()
