"""Option-critic transfer curve on the four rooms (Bacon, Harb & Precup 2017).

Run ``skillworks option-critic`` (``--help`` for the settings).
Per seed: uniform non-goal starts, goal G1 (the east doorway) for ``episodes``
episodes, then the goal moves to a random cell of the lower-right room
(:func:`transfer_goal`) for as many more; γ = 0.99; moves: intended with
probability 2/3, else one of the other three with 1/9 each (the slip replaces the
move, never an extra step).  Learners:

* ``OC 4`` / ``OC 8`` — tabular option-critic (:class:`options.critic.TabularOptionCritic`,
  defaults: the paper's learning rates 0.5 / 0.25 / 0.25, ε = 0.01, Q_Ω baseline, temperature 0.1),
  run by :func:`four_rooms_transfer`;
* ``AC-PG`` — the primitive actor-critic: the same learner with one option (its
  termination then has no effect: ``U(s′) = Q_Ω(s′)``, so the critic is TD on
  ``V = Q_Ω`` and ``Q_U``, and the actor is ``θ += α (e_a − π)(Q_U(s, a) − V(s))``);
* ``SARSA(0)`` — :class:`options.learners.SARSA` over the four primitive actions
  (α = 0.5, ε = 0.01): ``Q(s, a) += α (r + γ Q(s′, a′) − Q(s, a))``.

The optimal floor (value iteration: ``T(s) = 1 + min_a Σ_s′ P(s′|s, a) T(s′)``,
mean over starts of the optimal expected steps to the goal in force,
:func:`options.critic.mean_floor`) is drawn as its own curve.  The run folder holds
``config.json``, ``metrics.csv`` (one row per episode, written seed by seed, so
an interrupted run resumes), ``transfer.png`` and ``summary.md``.
"""

from __future__ import annotations

import os
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

import numpy as np
from tqdm.auto import tqdm

from options.critic import OptionCriticConfig, TabularOptionCritic, mean_floor
from options.env import OptionsEnv
from options.learners import SARSA
from options.option import Option
from worlds.grid import GridWorld
from worlds.layout import Layout
from worlds.layouts import FOUR_ROOMS, G1, G2

from ..commands import Command, check_ranges, doc_summary, experiment_main

__all__ = ["transfer_goals", "transfer_goal", "TransferRun", "four_rooms_transfer", "VARIANTS",
           "TransferConfig", "run_seed", "smooth", "run", "build_parser", "main"]

VARIANTS = ("OC 4", "OC 8", "AC-PG", "SARSA(0)")


# ======================================================================== the four-rooms transfer set-up
def transfer_goals(layout: Layout | None = None) -> list[tuple[int, int]]:
    """Cells of the lower-right room (the room of ``G2``; hallways excluded), row-major: where the goal moves."""
    layout = FOUR_ROOMS if layout is None else layout
    return sorted(layout.rooms[layout.room_of(G2)])


def transfer_goal(seed: int) -> tuple[int, int]:
    """The new goal of a seed: a cell of :func:`transfer_goals` drawn by ``default_rng([seed, 1])``."""
    goals = transfer_goals()
    return goals[int(np.random.default_rng([int(seed), 1]).integers(len(goals)))]


@dataclass(frozen=True)
class TransferRun:
    """One seed of the transfer experiment: per-episode ``steps`` and ``switches``, the new ``goal``,
    both floors and the learner's wall-clock ``seconds``."""

    steps: np.ndarray
    switches: np.ndarray
    goal: tuple[int, int]
    floor_before: float
    floor_after: float
    seconds: float


def four_rooms_transfer(config: OptionCriticConfig, n_before: int = 1000, n_after: int = 1000,
                        progress_bar: bool = False) -> TransferRun:
    """Bacon et al.'s set-up: four rooms, uniform non-goal starts, goal ``G1`` (east doorway) for
    ``n_before`` episodes, then the cell :func:`transfer_goal` of the config's seed for ``n_after``.

    Floors: :func:`options.critic.mean_floor` of both goals for the dynamics of :class:`worlds.grid.GridWorld`.
    """
    goal = transfer_goal(0 if config.seed is None else config.seed)
    env_a, env_b = GridWorld(start=None, goal=G1), GridWorld(start=None, goal=goal)
    oc = TabularOptionCritic(env_a, config)
    t0 = time.perf_counter()
    oc.learn(env_a, total_episodes=n_before, progress_bar=progress_bar)
    oc.learn(env_b, total_episodes=n_after, progress_bar=progress_bar)
    seconds = time.perf_counter() - t0
    return TransferRun(np.array([h["steps"] for h in oc.episode_stats]),
                       np.array([h["switches"] for h in oc.episode_stats]),
                       goal, mean_floor(env_a), mean_floor(env_b), seconds)


# ======================================================================== the experiment: four learners, a run folder
@dataclass
class TransferConfig:
    """Settings of the transfer experiment."""

    variants: tuple[Literal["OC 4", "OC 8", "AC-PG", "SARSA(0)"], ...] = VARIANTS
    """Learners: option-critic with 4 or 8 options, one option (actor-critic), SARSA(0) on primitives."""
    seeds: int = 5
    """Seeds per learner."""
    seed: int = 0
    """First seed."""
    episodes: int = 1000
    """Episodes before (and again after) the goal moves."""
    gamma: float = 0.99
    """Discount γ."""
    sarsa_alpha: float = 0.5
    """Step size of SARSA(0)."""
    sarsa_epsilon: float = 0.01
    """Exploration ε of SARSA(0)."""
    max_steps: int = 1000
    """Primitive step limit of an episode."""
    smooth: int = 20
    """Moving-average width of the plotted curves."""

    def __post_init__(self):
        self.variants = tuple(self.variants)
        for v in self.variants:
            if v not in VARIANTS:
                raise ValueError(f"unknown variant {v!r}; choose from {list(VARIANTS)}")
        check_ranges(self, positive=("seeds", "episodes", "max_steps", "smooth"), probabilities=("sarsa_epsilon",),
                     discounts=("gamma", "sarsa_alpha"))
        if self.episodes < 100:
            raise ValueError(f"episodes must be at least 100 (the summary averages the last 100), got {self.episodes}")


def run_seed(config: TransferConfig, variant: str, seed: int) -> list[int]:
    """Steps per episode of one learner over both phases.

    SARSA learns on the worlds wrapped with one-step primitive options; the
    protocol seeds only a learner's first reset (``seed``), so the second world
    is seeded here with ``seed + 1``.
    """
    if variant != "SARSA(0)":
        n_options = {"OC 4": 4, "OC 8": 8, "AC-PG": 1}[variant]
        oc_config = OptionCriticConfig(n_options=n_options, gamma=config.gamma, max_steps=config.max_steps, seed=seed)
        return [int(s) for s in four_rooms_transfer(oc_config, config.episodes, config.episodes).steps]
    actions = [Option.primitive(a) for a in range(4)]
    worlds = [OptionsEnv(GridWorld(start=None, goal=g), actions, config.gamma, max_steps=config.max_steps)
              for g in (G1, transfer_goal(seed))]
    worlds[1].reset(seed=seed + 1)
    sarsa = SARSA(worlds[0].env.n_cells, 4, alpha=config.sarsa_alpha, epsilon=config.sarsa_epsilon, seed=seed)
    for world in worlds:
        sarsa.learn(world, total_episodes=config.episodes)
    return [int(h["steps"]) for h in sarsa.episode_stats]


def smooth(curves: np.ndarray, width: int) -> np.ndarray:
    """Trailing moving average over ``width`` episodes (shorter at the start)."""
    c = np.cumsum(np.pad(curves, ((0, 0), (1, 0))), axis=1)
    idx = np.arange(1, curves.shape[1] + 1)
    lo = np.maximum(idx - width, 0)
    return (c[:, idx] - c[:, lo]) / (idx - lo)


def run(config: TransferConfig | None = None, run_dir: str | os.PathLike | None = None,
        progress: bool = True, *, tensorboard: bool = True) -> dict:
    """Run every (variant, seed) not yet in the run folder; plot; return a summary dictionary."""
    from skillworks.plots import plot_curves, summary_table
    from skillworks.runs import RunFolder

    config = config or TransferConfig()
    unknown = sorted(set(config.variants) - set(VARIANTS))
    if unknown:
        raise ValueError(f"unknown variants {unknown}; choose from {list(VARIANTS)}")
    run_dir = Path(run_dir or Path("runs") / f"option-critic-{time.strftime('%Y%m%d-%H%M%S')}")
    folder = RunFolder(run_dir, config, tensorboard=tensorboard)
    t0 = time.perf_counter()
    n = 2 * config.episodes
    seeds = [config.seed + i for i in range(config.seeds)]
    done = folder.prune_incomplete(("variant", "seed"), n)
    jobs = [(v, s) for v in config.variants for s in seeds if (v, s) not in done]
    for variant, seed in tqdm(jobs, desc="transfer runs", disable=not progress):
        steps = run_seed(config, variant, seed)
        folder.log_many([{"variant": variant, "seed": seed, "episode": e, "steps": s} for e, s in enumerate(steps)])

    curves = {v: np.zeros((len(seeds), n)) for v in config.variants}
    for r in folder.rows():
        if r["variant"] in curves and r["seed"] in seeds:
            curves[r["variant"]][seeds.index(r["seed"]), r["episode"]] = r["steps"]
    floor_a = mean_floor(GridWorld(start=None, goal=G1))
    floors = np.array([[floor_a] * config.episodes + [mean_floor(GridWorld(start=None, goal=transfer_goal(s)))]
                       * config.episodes for s in seeds])
    plot_curves(curves, run_dir / "transfer.png", xlabel="episode", ylabel="steps per episode (log scale)",
                logy=True, smooth=config.smooth, references={"optimal floor (mean over start states)": floors},
                title=f"Four rooms transfer: the goal moves after episode {config.episodes}")

    e = config.episodes
    windows = {"before the move (last 100)": slice(e - 100, e), "after the move (last 100)": slice(n - 100, n)}
    summary: dict = {"run_dir": str(run_dir), "floor_before": floor_a, "floor_after": float(floors[:, -1].mean())}
    tables = []
    for label, window in windows.items():
        finals = {v: c[:, window].mean(axis=1) for v, c in curves.items()}
        finals["optimal floor"] = floors[:, window].mean(axis=1)
        tables.append(f"### {label}\n\n" + summary_table(finals, metric="steps per episode"))
        summary[label] = {v: float(x.mean()) for v, x in finals.items()}
    text = ("# Option-critic transfer, four rooms\n\n" + "\n\n".join(tables)
            + f"\n\nnew goals: {[transfer_goal(s) for s in seeds]}\n")
    (run_dir / "summary.md").write_text(text, encoding="utf-8")
    summary["seconds"] = time.perf_counter() - t0
    folder.close()
    return summary


@dataclass
class TransferCommand(Command[TransferConfig]):
    """``skillworks option-critic``: the config's flags, ``--out``, ``--quiet``."""


def main(argv: list[str] | None = None) -> int:
    """``skillworks option-critic ...``."""
    return experiment_main("option-critic", TransferCommand, run, argv, doc_summary(__doc__))


if __name__ == "__main__":
    raise SystemExit(main())
