"""The four-room hallway experiments of Sutton, Precup & Singh (1999).

Run ``skillworks hallway`` (or ``python examples/hallway.py``).  Two parts:

(a) Planning.  SMDP value iteration (γ = 0.9) with the primitive actions A,
    the eight hallway options H, and both, for goal G1 (a hallway) and G2 (mid
    room).  Printed: sweeps until every state's value is within 1% of the
    fixed point (and exactly at it, for deterministic moves).  With H and G1
    under deterministic moves the fixed point is reached after 2 sweeps,
    while primitives spread the goal's value one cell per sweep.

(b) Learning.  SMDP Q-learning (ε = 0.1, α = 1/8, start in the upper-left
    corner, 2/3 + 3×1/9 moves) with A, H and A ∪ H on G1 and G2, over
    ``seeds`` seeds: steps per episode, mean with a 95% band.  The update is
    the one Q-learning update of :mod:`options.learners`, fed SMDP transitions::

        Q(s, o) ← Q(s, o) + α [ Σ_{i<k} γ^i r_i + γ^k max_{o' ∈ O(s')} Q(s', o') − Q(s, o) ]

Everything goes into a run folder: ``config.json``, ``metrics.csv`` (one row
per episode, appended run by run), ``planning.csv``, ``learning_G1.png``,
``learning_G2.png``, ``value_iteration.png`` and ``summary.md``.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from tqdm.auto import tqdm

from examples.runs import CsvLog, RunFolder, run_from_args
from options.hallway import hallway_options
from options.gradient import OptionPolicyGradient
from options.learners import SARSA, QLearning
from options.models import (
    TabularMDP, expected_steps, iterations_to_accuracy, min_expected_steps, option_models, primitive_options,
    smdp_value_iteration,
)
from worlds.grid import GridWorld
from worlds.layouts import FOUR_ROOMS, G1, G2, START

GOALS = {"G1": G1, "G2": G2}
OPTION_SETS = ("A", "H", "A+H")
LEARNERS = ("q-learning", "sarsa", "policy-gradient")


@dataclass
class HallwayConfig:
    """Settings of the hallway replication (defaults: the paper's, 30 seeds, < 2 min on 2 cores)."""

    goals: tuple[str, ...] = ("G1", "G2")
    option_sets: tuple[str, ...] = OPTION_SETS
    seeds: int = 30
    seed: int = 0
    episodes: int = 1000
    gamma: float = 0.9
    alpha: float = 0.125
    epsilon: float = 0.1
    slip: float = 1 / 3
    max_steps: int = 100_000
    learner: str = "q-learning"
    pg_alpha: float = 0.1
    workers: int = 2
    planning: bool = True
    plots: bool = True

    def __post_init__(self):
        self.goals = tuple(self.goals)
        self.option_sets = tuple(self.option_sets)
        for g in self.goals:
            if g not in GOALS:
                raise ValueError(f"unknown goal {g!r}; choose from {sorted(GOALS)}")
        for o in self.option_sets:
            if o not in OPTION_SETS:
                raise ValueError(f"unknown option set {o!r}; choose from {list(OPTION_SETS)}")
        if self.learner not in LEARNERS:
            raise ValueError(f"unknown learner {self.learner!r}; choose from {list(LEARNERS)}")
        if self.seeds < 1 or self.episodes < 1 or self.workers < 1:
            raise ValueError("seeds, episodes and workers must be positive")


def make_options(option_set: str, n_states: int):
    """A (primitive actions), H (hallway options) or A+H, as tabular options."""
    prims = primitive_options(n_states, 4)
    hall = hallway_options(FOUR_ROOMS)
    return {"A": prims, "H": hall, "A+H": prims + hall}[option_set]


# --------------------------------------------------------------------------- (a) planning
def planning(config: HallwayConfig) -> list[dict]:
    """Sweeps of SMDP value iteration until values are within 1% of (and exactly at) the fixed point."""
    rows = []
    for slip in sorted({0.0, config.slip}):
        for goal in config.goals:
            env = GridWorld(goal=GOALS[goal], slip=slip)
            mdp = TabularMDP.from_env(env)
            for option_set in ("A", "H", "A+H"):
                models = option_models(mdp, make_options(option_set, env.n_cells), config.gamma)
                V, history = smdp_value_iteration(models, mdp.terminal, tol=1e-13)
                rows.append({
                    "slip": round(slip, 6), "goal": goal, "options": option_set,
                    "sweeps_to_1pct": iterations_to_accuracy(history, V, rel=0.01),
                    "sweeps_to_exact": iterations_to_accuracy(history, V, atol=1e-9),
                    "v_start": float(V[env.start]),
                })
    return rows


# --------------------------------------------------------------------------- (b) learning
def learning_run(config: HallwayConfig, goal: str, option_set: str, seed: int) -> np.ndarray:
    """Steps per episode of one learning run (SMDP Q-learning by default; SARSA or REINFORCE over options)."""
    env = GridWorld(goal=GOALS[goal], start=START, slip=config.slip)
    options = make_options(option_set, env.n_cells)
    if config.learner == "policy-gradient":
        learner = OptionPolicyGradient(len(options), n_states=env.n_cells, alpha=config.pg_alpha, seed=seed)
    else:
        table = {"q-learning": QLearning, "sarsa": SARSA}[config.learner]
        learner = table(env.n_cells, len(options), alpha=config.alpha, epsilon=config.epsilon, seed=seed)
    history = learner.learn(env, options, config.episodes, config.gamma, seed=seed, max_steps=config.max_steps)
    return np.array([h["steps"] for h in history], dtype=np.int64)


def episodes_to_near_optimal(seed: int, config: HallwayConfig | None = None, goal: str = "G1",
                             option_set: str = "H", slip: float = 0.0, tolerance: float = 1.1,
                             max_episodes: int = 200) -> int | None:
    """Episodes of SMDP Q-learning until the greedy policy's exact expected steps from the start
    are within ``tolerance`` × the optimal expected steps over primitive policies (None if never)."""
    config = config or HallwayConfig()
    env = GridWorld(goal=GOALS[goal], start=START, slip=slip)
    mdp = TabularMDP.from_env(env)
    options = make_options(option_set, env.n_cells)
    optimal = min_expected_steps(mdp)[env.start]
    init = np.stack([o.init for o in options], axis=1)
    learner = QLearning(env.n_cells, len(options), alpha=config.alpha, epsilon=config.epsilon, seed=seed)
    env.reset(seed=seed)
    for episode in range(1, max_episodes + 1):
        obs, _ = env.reset()
        learner.run_episode(env, options, config.gamma, obs, max_steps=config.max_steps)
        choice = np.array([learner.predict(s, init[s]) if init[s].any() else -1 for s in range(env.n_cells)])
        if expected_steps(mdp, options, choice, env.start) <= tolerance * optimal:
            return episode
    return None


def _job(args):
    config, goal, option_set, seed = args
    return goal, option_set, seed, learning_run(config, goal, option_set, seed)


def run(config: HallwayConfig | None = None, run_dir: str | os.PathLike | None = None,
        progress: bool = True) -> dict:
    """Run (a) and (b); write the run folder; return a summary dictionary."""
    from examples.plots import plot_curves, summary_table

    config = config or HallwayConfig()
    run_dir = Path(run_dir or Path("runs") / f"hallway-{time.strftime('%Y%m%d-%H%M%S')}")
    folder = RunFolder(run_dir, config, tensorboard=False)
    t0 = time.perf_counter()
    summary: dict = {"run_dir": str(run_dir)}

    if config.planning:
        plan = planning(config)
        plan_log = CsvLog(run_dir / "planning.csv")
        if len(plan_log) == 0:  # deterministic: a resumed run keeps the rows it wrote
            plan_log.extend(plan)
        summary["planning"] = plan
        if config.plots:
            _plot_planning(config, run_dir / "value_iteration.png")

    done = folder.prune_incomplete(("goal", "options", "seed"), config.episodes)
    jobs = [(config, g, o, config.seed + i) for g in config.goals for o in config.option_sets
            for i in range(config.seeds) if (g, o, config.seed + i) not in done]
    bar = tqdm(total=len(jobs), desc="SMDP Q-learning runs", disable=not progress)
    with ProcessPoolExecutor(config.workers) if config.workers > 1 else _Inline() as pool:
        for goal, option_set, seed, steps in pool.map(_job, jobs):
            folder.log_many([{"goal": goal, "options": option_set, "seed": seed, "episode": e, "steps": int(s)}
                             for e, s in enumerate(steps)])
            bar.update()
    bar.close()

    per_run = curves(folder.rows(), config)
    finals = {}
    for goal in config.goals:
        per_set = {o: per_run[goal, o] for o in config.option_sets}
        if config.plots:
            plot_curves(per_set, run_dir / f"learning_{goal}.png", xlabel="episode", ylabel="steps per episode",
                        title=f"{config.learner} over options, goal {goal}", logy=True)
        finals.update({f"{goal} {o}": c[:, -max(1, config.episodes // 10):].mean(axis=1) for o, c in per_set.items()})
        summary[goal] = {o: {"first_episode_steps": float(c[:, 0].mean()), "final_steps": float(c[:, -1].mean())}
                         for o, c in per_set.items()}
    table = summary_table(finals, metric="steps per episode, last 10% of episodes")
    (run_dir / "summary.md").write_text(_summary_text(summary, table), encoding="utf-8")
    summary["seconds"] = time.perf_counter() - t0
    folder.close()
    return summary


def curves(rows: list[dict], config: HallwayConfig) -> dict[tuple[str, str], np.ndarray]:
    """Steps per episode as ``seeds × episodes`` arrays, keyed by ``(goal, option set)``, from metrics rows."""
    out = {}
    for goal in config.goals:
        for o in config.option_sets:
            arr = np.zeros((config.seeds, config.episodes))
            for r in rows:
                if r["goal"] == goal and r["options"] == o:
                    arr[r["seed"] - config.seed, r["episode"]] = r["steps"]
            out[goal, o] = arr
    return out


def _plot_planning(config: HallwayConfig, path: Path) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from worlds.grid import draw_grid

    env = GridWorld(goal=G1, slip=0.0)
    mdp = TabularMDP.from_env(env)
    fig, axes = plt.subplots(2, 3, figsize=(9, 6))
    for row, option_set in enumerate(("A", "H")):
        models = option_models(mdp, make_options(option_set, env.n_cells), config.gamma)
        _, history = smdp_value_iteration(models, mdp.terminal, n_iter=3)
        for col in range(3):
            ax = axes[row, col]
            ax.imshow(draw_grid(FOUR_ROOMS, values=history[col + 1], goal=G1, cell_px=12))
            ax.set_title(f"{'primitives' if option_set == 'A' else 'hallway options'}: sweep {col + 1}", fontsize=9)
            ax.axis("off")
    fig.suptitle("Value iteration, goal G1, deterministic moves")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _summary_text(summary: dict, table: str) -> str:
    lines = ["# Hallway replication", ""]
    if "planning" in summary:
        lines += ["## Planning: sweeps of SMDP value iteration", "",
                  "| moves | goal | options | sweeps to 1% | sweeps to fixed point |", "|---|---|---|---|---|"]
        for r in summary["planning"]:
            moves = "deterministic" if r["slip"] == 0 else f"slip {r['slip']:.3f}"
            lines.append(f"| {moves} | {r['goal']} | {r['options']} | {r['sweeps_to_1pct']} | {r['sweeps_to_exact']} |")
        lines.append("")
    lines += ["## Learning: SMDP Q-learning", "", table, ""]
    return "\n".join(lines)


class _Inline:
    """A stand-in for a process pool with one worker: runs jobs in this process."""

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        return False

    @staticmethod
    def map(fn, jobs):
        return map(fn, jobs)


# --------------------------------------------------------------------------- CLI
def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="skillworks hallway", description=__doc__.split("\n\n")[0],
                                formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    d = HallwayConfig()
    p.add_argument("--seeds", type=int, default=d.seeds, help="seeds per (goal, option set)")
    p.add_argument("--seed", type=int, default=d.seed, help="first seed")
    p.add_argument("--episodes", type=int, default=d.episodes, help="episodes per run")
    p.add_argument("--goals", nargs="+", default=list(d.goals), choices=sorted(GOALS))
    p.add_argument("--options", nargs="+", default=list(d.option_sets), choices=OPTION_SETS, dest="option_sets")
    p.add_argument("--alpha", type=float, default=d.alpha, help="step size α")
    p.add_argument("--epsilon", type=float, default=d.epsilon, help="exploration ε")
    p.add_argument("--learner", default=d.learner, choices=LEARNERS, help="high-level learner over the options")
    p.add_argument("--slip", type=float, default=d.slip, help="probability that another move replaces the intended one")
    p.add_argument("--workers", type=int, default=d.workers, help="worker processes")
    p.add_argument("--no-planning", action="store_false", dest="planning", help="skip part (a)")
    p.add_argument("--run-dir", default=None, help="run folder (default runs/hallway-<time>); an existing one resumes")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.add_argument("--world", choices=WORLDS, default="grid",
                   help="grid: this replication; continuous: the pymunk four rooms with skills as options "
                        "(examples/hallway_continuous.py, its own flags)")
    return p


WORLDS = ("grid", "continuous")


def main(argv: list[str] | None = None) -> dict:
    pre = argparse.ArgumentParser(add_help=False)
    pre.add_argument("--world", choices=WORLDS, default="grid")
    known, rest = pre.parse_known_args(sys.argv[1:] if argv is None else argv)
    if known.world == "continuous":
        from examples.hallway_continuous import main as continuous_main
        return continuous_main(rest)
    return run_from_args(HallwayConfig, run, build_parser().parse_args(argv))


if __name__ == "__main__":
    main()
