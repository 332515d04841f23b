"""The four-room hallway experiments of Sutton, Precup & Singh (1999).

Run ``skillworks hallway`` (``--help`` for the flags).  Two parts:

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
``--world continuous`` runs :mod:`skillworks.tasks.hallway.continuous` instead.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, Literal

import numpy as np
import tyro
from tqdm.auto import tqdm

from options.batched_learners import BatchedConfig, TabularRun, learn_runs
from options.env import OptionsEnv
from options.gradient import OptionPolicyGradient
from options.room_options import hallway_options
from options.learners import SARSA, QLearning
from options.models import (
    TabularMDP, expected_steps, iterations_to_accuracy, min_expected_steps, option_models, primitive_options,
    smdp_value_iteration,
)
from worlds.grid import GridWorld
from worlds.layouts import FOUR_ROOMS, G1, G2, START

from skillworks.commands import Command, check_ranges, doc_summary, experiment_main
from skillworks.plots import plot_curves, summary_table
from skillworks.processes import process_pool
from skillworks.runs import CsvLog, RunFolder, default_run_dir

GOALS = {"G1": G1, "G2": G2}
OPTION_SETS = ("A", "H", "A+H")
LEARNERS = ("q-learning", "sarsa", "policy-gradient")
LEARNER_TITLES = {"q-learning": "SMDP Q-learning", "sarsa": "SMDP SARSA", "policy-gradient": "REINFORCE"}


@dataclass
class HallwayConfig:
    """Settings of the hallway replication (defaults: the paper's, 30 seeds, about 20 s on 2 cores)."""

    goals: tuple[Literal["G1", "G2"], ...] = ("G1", "G2")
    """Goals: G1 the east hallway, G2 mid lower-right room."""
    option_sets: Annotated[tuple[Literal["A", "H", "A+H"], ...], tyro.conf.arg(name="options")] = OPTION_SETS
    """Option sets: A primitive actions, H hallway options, A+H both."""
    seeds: int = 30
    """Seeds per (goal, option set)."""
    seed: int = 0
    """First seed."""
    episodes: int = 1000
    """Episodes per learning run."""
    gamma: float = 0.9
    """Discount γ."""
    alpha: float = 0.125
    """Step size α of Q-learning and SARSA."""
    epsilon: float = 0.1
    """Exploration ε."""
    slip: float = 1 / 3
    """Probability that another move replaces the intended one."""
    max_steps: int = 100_000
    """Primitive step limit of an episode."""
    learner: Literal["q-learning", "sarsa", "policy-gradient"] = "q-learning"
    """High-level learner over the options."""
    pg_alpha: float = 0.1
    """Step size of the policy-gradient learner."""
    workers: int = 2
    """Worker processes (of the per-seed path)."""
    vectorised: bool = True
    """Run Q-learning and SARSA for every (goal, option set, seed) at once in numpy
    (:mod:`options.batched_learners`), with the same steps per episode as the per-seed path, seed for
    seed; off, each seed is one run on ``workers`` processes."""
    planning: bool = True
    """Run part (a), planning by SMDP value iteration."""
    plots: bool = True
    """Write the PNG figures."""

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
        check_ranges(self, positive=("seeds", "episodes", "workers", "max_steps"), probabilities=("slip", "epsilon"),
                     discounts=("gamma",))
        if not (self.alpha > 0 and self.pg_alpha > 0):
            raise ValueError(f"step sizes must be positive, got alpha={self.alpha}, pg_alpha={self.pg_alpha}")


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
    """Steps per episode of one learning run (SMDP Q-learning by default; SARSA or REINFORCE over options).

    The learner and the first reset of the world share ``seed``; the episode is cut at ``max_steps``.
    """
    world = GridWorld(goal=GOALS[goal], start=START, slip=config.slip)
    options = make_options(option_set, world.n_cells)
    env = OptionsEnv(world, options, config.gamma, max_steps=config.max_steps)
    if config.learner == "policy-gradient":
        learner = OptionPolicyGradient(len(options), n_states=world.n_cells, alpha=config.pg_alpha, seed=seed)
    else:
        table = {"q-learning": QLearning, "sarsa": SARSA}[config.learner]
        learner = table(world.n_cells, len(options), alpha=config.alpha, epsilon=config.epsilon, seed=seed)
    learner.learn(env, total_episodes=config.episodes)
    return np.array([h["steps"] for h in learner.episode_stats], dtype=np.int64)


def learning_runs(config: HallwayConfig, jobs: list[tuple[str, str, int]]) -> list[np.ndarray]:
    """Steps per episode of every ``(goal, option set, seed)`` job, learnt together
    (:func:`options.batched_learners.learn_runs`): the numbers :func:`learning_run` gives, job by job."""
    if config.learner not in ("q-learning", "sarsa"):
        raise ValueError(f"the vectorised path runs q-learning and sarsa, not {config.learner!r}")
    worlds = {g: GridWorld(goal=GOALS[g], start=START, slip=config.slip) for g in {g for g, _, _ in jobs}}
    sets = {o: make_options(o, next(iter(worlds.values())).n_cells) for o in {o for _, o, _ in jobs}}
    runs = [TabularRun(worlds[g], sets[o], seed) for g, o, seed in jobs]
    batched = BatchedConfig(learner=config.learner, episodes=config.episodes, gamma=config.gamma,
                            alpha=config.alpha, epsilon=config.epsilon, max_steps=config.max_steps)
    return list(learn_runs(runs, batched).steps)


def episodes_to_near_optimal(seed: int, config: HallwayConfig | None = None, goal: str = "G1",
                             option_set: str = "H", slip: float = 0.0, tolerance: float = 1.1,
                             max_episodes: int = 200) -> int | None:
    """Episodes of SMDP Q-learning until the greedy policy's exact expected steps from the start
    are within ``tolerance`` × the optimal expected steps over primitive policies (None if never)."""
    config = config or HallwayConfig()
    world = GridWorld(goal=GOALS[goal], start=START, slip=slip)
    mdp = TabularMDP.from_env(world)
    options = make_options(option_set, world.n_cells)
    optimal = min_expected_steps(mdp)[world.start]
    init = np.stack([o.init for o in options], axis=1)
    learner = QLearning(world.n_cells, len(options), alpha=config.alpha, epsilon=config.epsilon, seed=seed)

    reached: list[int] = []

    def keep_going(stats: dict) -> bool:
        """``False`` (stop) once the greedy policy is within ``tolerance`` of the optimum."""
        choice = np.array([learner.predict(s, deterministic=True, action_masks=init[s])[0] if init[s].any() else -1
                           for s in range(world.n_cells)])
        if expected_steps(mdp, options, choice, world.start) <= tolerance * optimal:
            reached.append(learner.num_episodes)
            return False
        return True

    learner.learn(OptionsEnv(world, options, config.gamma, max_steps=config.max_steps),
                  total_episodes=max_episodes, callback=keep_going)
    return reached[0] if reached else None


def _job(args):
    config, goal, option_set, seed = args
    return goal, option_set, seed, learning_run(config, goal, option_set, seed)


def run(config: HallwayConfig | None = None, run_dir: str | os.PathLike | None = None,
        progress: bool = True, *, tensorboard: bool = True) -> dict:
    """Run (a) and (b); write the run folder; return a summary dictionary."""
    config = config or HallwayConfig()
    run_dir = Path(run_dir or default_run_dir("hallway"))
    with RunFolder(run_dir, config, tensorboard=tensorboard) as folder:  # locked until the run ends
        return _run(config, run_dir, folder, progress)


def _run(config: HallwayConfig, run_dir: Path, folder: RunFolder, progress: bool) -> dict:
    t0 = time.perf_counter()
    summary: dict = {"run_dir": str(run_dir)}

    if config.planning:
        plan = planning(config)
        plan_log = CsvLog(run_dir / "planning.csv")
        if plan_log.rows() != CsvLog.round_trip(plan):  # absent, torn or stale: the whole table, atomically
            plan_log.replace(plan)
        summary["planning"] = plan
        if config.plots:
            _plot_planning(config, run_dir / "value_iteration.png")

    done = folder.prune_incomplete(("goal", "options", "seed"), config.episodes)
    jobs = [(config, g, o, config.seed + i) for g in config.goals for o in config.option_sets
            for i in range(config.seeds) if (g, o, config.seed + i) not in done]
    bar = tqdm(total=len(jobs), desc="SMDP Q-learning runs", disable=not progress)
    if jobs and config.vectorised and config.learner != "policy-gradient":
        keys = [j[1:] for j in jobs]
        folder.log_many([row for (goal, option_set, seed), steps in zip(keys, learning_runs(config, keys))
                         for row in _rows(goal, option_set, seed, steps)])       # one write for every run
        bar.update(len(jobs))
    else:
        with process_pool(config.workers) if config.workers > 1 else _Inline() as pool:  # workers end with us
            for goal, option_set, seed, steps in pool.map(_job, jobs):
                folder.log_many(_rows(goal, option_set, seed, steps))
                bar.update()
    bar.close()

    per_run = curves(folder.rows(), config)
    finals = {}
    for goal in config.goals:
        per_set = {o: per_run[goal, o] for o in config.option_sets}
        if config.plots:
            plot_curves({_SET_NAMES[o]: c for o, c in per_set.items()}, run_dir / f"learning_{goal}.png",
                        xlabel="episode", ylabel="steps per episode (log scale)",
                        title=f"{LEARNER_TITLES[config.learner]} over options, goal {goal}", logy=True)
        finals.update({f"{goal} {o}": c[:, -max(1, config.episodes // 10):].mean(axis=1) for o, c in per_set.items()})
        summary[goal] = {o: {"first_episode_steps": float(c[:, 0].mean()), "final_steps": float(c[:, -1].mean())}
                         for o, c in per_set.items()}
    table = summary_table(finals, metric="steps per episode, last 10% of episodes")
    (run_dir / "summary.md").write_text(_summary_text(summary, table), encoding="utf-8")
    summary["seconds"] = time.perf_counter() - t0
    return summary


def _rows(goal: str, option_set: str, seed: int, steps: np.ndarray) -> list[dict]:
    return [{"goal": goal, "options": option_set, "seed": seed, "episode": e, "steps": int(s)}
            for e, s in enumerate(steps)]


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


_SET_NAMES = {"A": "primitives (A)", "H": "hallway options (H)", "A+H": "both (A+H)"}  # plot legends


def planning_figure(config: HallwayConfig):
    """The value-iteration picture: ``V`` after sweeps 1–3, primitives vs hallway options, one colour bar.

    All six panels share one viridis scale (0 to the largest value drawn), shown by the colour bar.
    Returns a ``matplotlib.figure.Figure`` (not pyplot-managed).
    """
    from matplotlib.cm import ScalarMappable
    from matplotlib.colors import Normalize
    from matplotlib.figure import Figure

    from worlds.grid import draw_grid

    env = GridWorld(goal=G1, slip=0.0)
    mdp = TabularMDP.from_env(env)
    histories = {}
    for option_set in ("A", "H"):
        models = option_models(mdp, make_options(option_set, env.n_cells), config.gamma)
        histories[option_set] = smdp_value_iteration(models, mdp.terminal, n_iter=3)[1]
    vmax = max(float(np.nanmax(h[col + 1])) for h in histories.values() for col in range(3))
    vmax = vmax if vmax > 0 else 1.0
    fig = Figure(figsize=(9.6, 6.2), dpi=110)
    axes = fig.subplots(2, 3)
    for row, option_set in enumerate(("A", "H")):
        for col in range(3):
            ax = axes[row, col]
            ax.imshow(draw_grid(FOUR_ROOMS, values=histories[option_set][col + 1], goal=G1, cell_px=12,
                                vmin=0.0, vmax=vmax))
            ax.plot(G1[1] * 12 + 5.5, G1[0] * 12 + 5.5, marker="*", markersize=11, color="red",
                    markeredgecolor="white", linestyle="none", label="goal G1")
            ax.set_title(f"{_SET_NAMES[option_set]}: sweep {col + 1}", fontsize=10)
            ax.set_xticks([])
            ax.set_yticks([])
    fig.suptitle(f"SMDP value iteration: V after each sweep, goal G1 (red star), deterministic moves, "
                 f"γ = {config.gamma:g}")
    fig.tight_layout(rect=(0, 0, 0.9, 1))
    cax = fig.add_axes((0.91, 0.12, 0.02, 0.76))
    cbar = fig.colorbar(ScalarMappable(norm=Normalize(0.0, vmax), cmap="viridis"), cax=cax)
    cbar.set_label("state value V(s) (discounted return)")
    return fig


def _plot_planning(config: HallwayConfig, path: Path) -> None:
    planning_figure(config).savefig(path)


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
@dataclass
class HallwayCommand(Command[HallwayConfig]):
    """``skillworks hallway``: the config's flags, ``--out``, ``--quiet`` and ``--world``."""

    world: Literal["grid", "continuous"] = "grid"
    """grid: this replication; continuous: the pymunk four rooms with skills as options (its own flags)."""


def main(argv: list[str] | None = None) -> int:
    """``skillworks hallway [--world grid|continuous] ...``."""
    argv = list(sys.argv[1:] if argv is None else argv)
    pre = argparse.ArgumentParser(add_help=False)
    pre.add_argument("--world", default="grid")
    known, _ = pre.parse_known_args(argv)
    if known.world == "continuous":
        from skillworks.tasks.hallway.continuous import main as continuous_main
        return continuous_main(argv)
    return experiment_main("hallway", HallwayCommand, run, argv, doc_summary(__doc__))


if __name__ == "__main__":
    sys.exit(main())
