"""SMDP Q-learning with the hallway options in the four rooms (Sutton, Precup & Singh 1999).

One file, read top to bottom: the settings are a dataclass (its fields are the flags,
``python examples/hallway.py --help``), then the world, the three option sets — the
primitive actions A, the eight hallway options H, and both — and SMDP Q-learning over
each, seed by seed.  It prints the learning curves' summary: steps per episode early and
late, mean over seeds with a 95% interval.  ``skillworks hallway`` is the full
replication (planning, figures, a resumable run folder).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np
import tyro

from options.env import OptionsEnv
from options.room_options import hallway_options
from options.learners import QLearning
from options.models import primitive_options
from skillworks.plots import mean_ci
from worlds.grid import GridWorld
from worlds.layouts import FOUR_ROOMS, G1, G2, START


@dataclass
class Args:
    goal: Literal["G1", "G2"] = "G1"
    """G1: the east hallway; G2: the middle of the lower-right room."""
    seeds: int = 10
    """Learning runs per option set."""
    seed: int = 0
    """First seed."""
    episodes: int = 200
    """Episodes per run."""
    gamma: float = 0.9
    """Discount γ."""
    alpha: float = 0.125
    """Step size α."""
    epsilon: float = 0.1
    """Exploration ε."""
    slip: float = 1 / 3
    """Probability that another move replaces the intended one."""
    max_steps: int = 100_000
    """Primitive step limit of an episode."""


if __name__ == "__main__":
    args = tyro.cli(Args)

    # the world: the upper-left start, +1 at the goal, 2/3 intended move and 1/9 each other one
    world = GridWorld(goal={"G1": G1, "G2": G2}[args.goal], start=START, slip=args.slip)

    # the option sets: each option is a tabular (initiation, policy, termination) triple
    primitives = primitive_options(world.n_cells, 4)
    hallways = hallway_options(FOUR_ROOMS)
    option_sets = {"A": primitives, "H": hallways, "A+H": primitives + hallways}

    # SMDP Q-learning: Q(s, o) += α [Σ γ^i r_i + γ^k max_o' Q(s', o') − Q(s, o)] after each option;
    # the OptionsEnv runs one option per step and hands the learner that exact SMDP transition
    curves = {}
    for name, options in option_sets.items():
        env = OptionsEnv(world, options, args.gamma, max_steps=args.max_steps)
        runs = []
        for seed in range(args.seed, args.seed + args.seeds):
            learner = QLearning(world.n_cells, len(options), alpha=args.alpha, epsilon=args.epsilon, seed=seed)
            learner.learn(env, total_episodes=args.episodes)
            runs.append([h["steps"] for h in learner.episode_stats])
        curves[name] = np.array(runs, dtype=float)                  # seeds × episodes

    # the curve summary: steps per episode over the first and the last 10% of the episodes
    window = max(1, args.episodes // 10)
    print(f"SMDP Q-learning, goal {args.goal}, {args.seeds} seeds, {args.episodes} episodes: "
          f"steps per episode (mean ± 95% CI over seeds)")
    print(f"{'options':8s} {'first ' + str(window):>22s} {'last ' + str(window):>22s}")
    for name, curve in curves.items():
        cells = []
        for part in (curve[:, :window], curve[:, -window:]):
            mean, half, _ = mean_ci(part.mean(axis=1))
            cells.append(f"{float(mean):.1f}" + ("" if np.isnan(half) else f" ± {float(half):.1f}"))
        print(f"{name:8s} {cells[0]:>22s} {cells[1]:>22s}")
