"""Kitchen half of ``bench_hierarchy``: the hierarchical agent vs flat PPO on the 3-block kitchen, side by side.

* **Hierarchical** (ours): the shipped ES-tuned kitchen skills (gripper: approach,
  grasp, carry, place per block) as options; SMDP Q-learning on the block-status
  abstraction for ``episodes`` high-level episodes per seed; then the greedy
  policy on ``eval_episodes`` fresh kitchens (random blocks).  Its primitive-step
  budget counts the skills' ES training (recorded when they were shipped) plus
  every primitive step of high-level learning (evaluation not counted).
* **Flat PPO** (stable-baselines3, ``MlpPolicy``) on the primitive actions of the
  same world and observation, with the *dense* shaped reward of the world (the
  sparse one gives it nothing to climb), ``ppo_factor ×`` the hierarchical
  budget (median over seeds); evaluated deterministically on the same number
  of fresh kitchens.  Success = every block in its target within the episode's
  ``max_episode_steps`` (the same limit for both).

:func:`kitchen_figures` prints the report, the two JSON figure lines
``kitchen3_success`` and ``kitchen3_flat_ppo_success`` (budgets in the unit
text) and draws ``docs/img/kitchen_hierarchy.png`` (fraction cleared against
primitive steps, both agents).  ``python benchmarks/_kitchen_tasks.py --quick``
is a small smoke run; ``--results FILE`` saves every per-seed curve and
``--from-results FILE`` reports and plots them again without running anything.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from benchmarks._report import emit  # noqa: E402
from options.kitchen import kitchen_world  # noqa: E402
from skills.kitchen import load_skills  # noqa: E402
from skillworks.experiments.kitchen import KitchenConfig, learn_high_level, training_info  # noqa: E402
from skillworks.processes import process_pool  # noqa: E402

PLOT = ROOT / "docs" / "img" / "kitchen_hierarchy.png"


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


def _map(fn, jobs: list, workers: int) -> list:
    if workers > 1 and len(jobs) > 1:
        with process_pool(min(workers, len(jobs))) as pool:  # workers end with this process
            return list(pool.map(fn, jobs))
    return [fn(j) for j in jobs]


def kitchen_hierarchical(seeds: int = 5, episodes: int = 100, eval_every: int = 25, eval_episodes: int = 50,
                         max_episode_steps: int = 300, n_blocks: int = 3, workers: int = 1) -> dict:
    """Per seed: the greedy evaluation curve and the primitive-step budget (module docstring)."""
    jobs = [(s, episodes, eval_every, eval_episodes, max_episode_steps, n_blocks) for s in range(seeds)]
    runs = _map(_hier_seed, jobs, workers)
    return {"runs": runs, "skill_steps": int(training_info("grip").get("skill_steps", 0)), "episodes": episodes,
            "eval_episodes": eval_episodes}


def _ppo_eval(model, n_episodes: int, seed: int, max_episode_steps: int, n_blocks: int) -> float:
    env = kitchen_world("grip", n_blocks, max_episode_steps, reward="dense")
    cleared = 0
    for ep in range(n_episodes):
        obs, _ = env.reset(seed=seed + ep)
        while True:
            action, _ = model.predict(obs, deterministic=True)
            obs, _, terminated, truncated, _ = env.step(action)
            if terminated or truncated:
                break
        cleared += bool(terminated)
    return cleared / n_episodes


def _ppo_seed(args: tuple[int, int, int, int, int, int, int]) -> dict:
    seed, budget_steps, eval_episodes, checkpoints, max_episode_steps, n_blocks, n_envs = args
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.env_util import make_vec_env

    torch.set_num_threads(1)
    eval_seed = 10 ** 6 + 1000 * seed

    class Checkpoints(BaseCallback):
        def __init__(self, marks):
            super().__init__()
            self.marks, self.points = list(marks), []

        def _on_step(self) -> bool:
            if self.marks and self.num_timesteps >= self.marks[0]:
                self.marks.pop(0)
                n = eval_episodes if not self.marks else max(10, eval_episodes // 5)
                self.points.append((int(self.num_timesteps),
                                    _ppo_eval(self.model, n, eval_seed, max_episode_steps, n_blocks)))
            return True

    t = time.time()
    venv = make_vec_env(lambda: kitchen_world("grip", n_blocks, max_episode_steps, reward="dense"), n_envs=n_envs,
                        seed=seed)
    model = PPO("MlpPolicy", venv, seed=seed, n_steps=256, batch_size=256, verbose=0, device="cpu")
    cb = Checkpoints([int(budget_steps * (k + 1) / checkpoints) for k in range(checkpoints)])
    model.learn(total_timesteps=budget_steps, callback=cb)
    if cb.marks:  # the last rollout ended just short of the final mark
        cb.points.append((int(model.num_timesteps), _ppo_eval(model, eval_episodes, eval_seed, max_episode_steps,
                                                              n_blocks)))
    run = {"x": [p[0] for p in cb.points], "cleared": [p[1] for p in cb.points], "budget": cb.points[-1][0],
           "trained": int(model.num_timesteps), "seconds": time.time() - t}
    print(f"  flat PPO seed {seed}: success {run['cleared'][-1]:.2f} after {run['budget']} primitive steps; "
          f"{run['seconds']:.0f} s", flush=True)
    return run


def kitchen_flat_ppo(budget_steps: int, seeds: int = 5, eval_episodes: int = 50, checkpoints: int = 4,
                     max_episode_steps: int = 300, n_blocks: int = 3, n_envs: int = 8, workers: int = 1) -> dict:
    """stable-baselines3 PPO (8 envs, 256-step rollouts, batch 256) with ``budget_steps`` primitive steps per seed;
    success at ``checkpoints`` evenly spaced points (the last on ``eval_episodes`` kitchens)."""
    jobs = [(s, budget_steps, eval_episodes, checkpoints, max_episode_steps, n_blocks, n_envs) for s in range(seeds)]
    return {"runs": _map(_ppo_seed, jobs, workers), "budget": budget_steps, "eval_episodes": eval_episodes}


def plot(hier: dict, flat: dict, path: Path = PLOT) -> Path:
    """Fraction of evaluation kitchens cleared against primitive steps spent (log x), medians and ranges over seeds."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import matplotlib.ticker

    fig, ax = plt.subplots(figsize=(6.4, 3.8), dpi=110)
    try:
        for runs, label, color in ((hier["runs"], "options + SMDP Q-learning (ours)", "C0"),
                                   (flat["runs"], "flat PPO, dense reward (stable-baselines3)", "C3")):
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
        ax.set_xlim(0.8 * hier["skill_steps"], 1.3 * max(max(r["x"]) for r in flat["runs"]))
        ax.set_ylim(-0.03, 1.03)
        ax.set_xlabel("primitive steps (skill training included)")
        ax.set_ylabel("fraction of kitchens cleared")
        ax.set_title("Kitchen, 3 blocks: hierarchy vs flat PPO")
        ax.grid(True, alpha=0.3)
        ax.legend(frameon=False, fontsize=8, loc="center right")
        fig.tight_layout()
        path.parent.mkdir(parents=True, exist_ok=True)
        fig.savefig(path)
    finally:
        plt.close(fig)
    return path


def kitchen_figures(seeds: int = 5, episodes: int = 100, eval_episodes: int = 50, ppo_factor: float = 10.0,
                    ppo_seeds: int | None = None, max_episode_steps: int = 300, draw: bool = True,
                    ppo_steps: int | None = None, workers: int = 1, results: str | Path | None = None) -> list[dict]:
    """Run both agents, print the report and the two figure lines; return the lines.

    PPO gets ``ppo_factor ×`` the hierarchical budget (median over seeds), or ``ppo_steps`` when given.
    ``results`` names a JSON file for every per-seed curve of both agents (:func:`report` reads it back).
    """
    print(f"kitchen, 3 blocks, episodes of at most {max_episode_steps} primitive steps")
    hier = kitchen_hierarchical(seeds, episodes, max(1, episodes // 4), eval_episodes, max_episode_steps,
                                workers=workers)
    budget = int(np.median([r["budget"] for r in hier["runs"]]))
    if ppo_steps is not None:
        ppo_factor = ppo_steps / budget
    flat = kitchen_flat_ppo(int(ppo_factor * budget), ppo_seeds or seeds, eval_episodes,
                            max_episode_steps=max_episode_steps, workers=workers)
    if results is not None:
        Path(results).write_text(json.dumps({"hierarchical": hier, "flat_ppo": flat}, indent=1) + "\n",
                                 encoding="utf-8")
    return report(hier, flat, draw)


def report(hier: dict, flat: dict, draw: bool = True) -> list[dict]:
    """The summary, the plot and the two JSON figure lines of finished runs (``budget_steps=`` in the texts)."""
    seeds, episodes, eval_episodes = len(hier["runs"]), hier["episodes"], hier["eval_episodes"]
    ours = float(np.median([r["cleared"][-1] for r in hier["runs"]]))
    budget = int(np.median([r["budget"] for r in hier["runs"]]))
    learn = budget - hier["skill_steps"]
    peer = float(np.median([r["cleared"][-1] for r in flat["runs"]]))
    ppo_budget = int(np.median([r["x"][-1] for r in flat["runs"]]))  # steps when the final policy was evaluated
    factor = ppo_budget / budget
    print(f"  hierarchical: {ours:.2f} cleared (median of {seeds} seeds) with {budget} primitive steps "
          f"({hier['skill_steps']} skill training + {learn} high level, {episodes} high-level episodes)")
    print(f"  flat PPO:     {peer:.2f} cleared (median of {len(flat['runs'])} seeds) with {ppo_budget} primitive steps "
          f"({factor:.1f}x)")
    if draw:
        print(f"  plot: {plot(hier, flat)}")
    unit = (f"fraction of {eval_episodes} greedy episodes clearing the kitchen, median of {seeds} seeds, after "
            f"{episodes} high-level episodes; budget_steps={budget} (skill training {hier['skill_steps']} + "
            f"high level {learn})")
    peer_name = f"flat PPO (stable-baselines3, dense reward), budget_steps={ppo_budget} ({factor:.1f}x)"
    lines = [emit("kitchen3_success", ours, unit, peer_name, peer, None if peer == 0 else ours / peer,
                  budget_steps=budget, peer_budget_steps=ppo_budget)]
    unit_ppo = (f"fraction of {eval_episodes} deterministic episodes clearing the kitchen, median of "
                f"{len(flat['runs'])} seeds; budget_steps={ppo_budget} ({factor:.1f}x the hierarchy's {budget})")
    lines.append(emit("kitchen3_flat_ppo_success", peer, unit_ppo,
                      f"options + SMDP Q-learning, budget_steps={budget}", ours, None if ours == 0 else peer / ours,
                      budget_steps=ppo_budget, peer_budget_steps=budget))
    return lines


def kitchen(seeds: int = 5, ppo_steps: int | None = None, full: bool = False, workers: int = 1) -> list[dict]:
    """The ``bench_hierarchy`` task: 100 high-level episodes per seed; PPO at 10× the hierarchy's steps
    (``ppo_steps`` overrides; ``full`` changes nothing here: the fair budget is the default)."""
    return kitchen_figures(seeds, ppo_steps=ppo_steps, workers=workers)


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--seeds", type=int, default=5)
    p.add_argument("--ppo-seeds", type=int, default=None)
    p.add_argument("--episodes", type=int, default=100)
    p.add_argument("--eval-episodes", type=int, default=50)
    p.add_argument("--ppo-factor", type=float, default=10.0)
    p.add_argument("--ppo-steps", type=int, default=None, help="PPO steps per seed (overrides --ppo-factor)")
    p.add_argument("--workers", type=int, default=min(2, os.cpu_count() or 1), help="processes for the seeds")
    p.add_argument("--results", default=None, help="write every per-seed curve to this JSON file")
    p.add_argument("--from-results", default=None, help="report (and plot) the runs saved by --results; run nothing")
    p.add_argument("--quick", action="store_true", help="smoke run: 2 seeds, 8 episodes, PPO 0.5x, no plot")
    a = p.parse_args(argv)
    if a.from_results:
        saved = json.loads(Path(a.from_results).read_text(encoding="utf-8"))
        report(saved["hierarchical"], saved["flat_ppo"])
    elif a.quick:
        kitchen_figures(2, 8, 5, 0.5, draw=False, workers=a.workers)
    else:
        kitchen_figures(a.seeds, a.episodes, a.eval_episodes, a.ppo_factor, a.ppo_seeds, ppo_steps=a.ppo_steps,
                        workers=a.workers, results=a.results)


if __name__ == "__main__":
    main()
