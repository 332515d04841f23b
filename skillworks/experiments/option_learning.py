"""Learning about options without executing them, and options found by discovery.

Run ``skillworks option-learning`` (``--help`` for the flags).
Parts (a) and (b) each get their own run folder under ``--out``:

(a) ``intra/`` — intra-option Q-learning (Sutton, Precup & Singh 1999) on the
    four rooms, goal G1, γ = 0.9, 2/3 + 3×1/9 moves.  The behaviour is uniformly
    random *primitive* actions from uniformly random start cells; no option is
    ever executed, yet after every step every hallway option whose policy takes
    the same action is updated::

        Q(s, o) ← Q(s, o) + α [ r + γ ((1 − β_o(s')) Q(s', o) + β_o(s') max_o' Q(s', o')) − Q(s, o) ]

    with ``α_n = n(s, o)^−0.8``.  Logged every ``eval_every`` steps: the RMS and
    max error against the exact option values ``Q_O*`` (exact option models +
    SMDP value iteration, :mod:`options.models`) over the pairs ``s ∈ I_o``,
    ``s`` not the goal.  Plot ``plots/intra_error.png``.

(b) ``discovery/`` — options found automatically (:mod:`options.graph`:
    betweenness bottlenecks with 2-step suppression, subgoal options trained by
    value iteration) against the hand-designed hallway options: SMDP value
    iteration sweeps to 1% of the fixed point, and SMDP Q-learning (ε = 0.1,
    α = 1/8, start in the upper-left corner) with A (primitives), A+H (hallway
    options) and A+D (discovered options), steps per episode over seeds.
    Plot ``plots/discovery_learning.png``.

(c) Interruption (in ``summary.md``): exact values from the start cell of
    greedy selection over ``Q_O*`` with the hallway options, call-and-return
    (the SMDP-optimal policy) vs interrupted whenever another option's value is
    higher (:func:`options.interruption.interruption_values`).

``summary.md`` in the run folder collects the numbers.
:func:`intra_option_value_error` is the benchmark figure of part (a).
"""

from __future__ import annotations

import os
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

import numpy as np
from tqdm.auto import tqdm

from options.env import OptionsEnv
from options.graph import discover_options
from options.room_options import hallway_options
from options.interruption import interruption_values
from options.intra import IntraOptionQLearning
from options.learners import QLearning
from options.models import TabularMDP, iterations_to_accuracy, option_models, primitive_options, smdp_value_iteration
from worlds.grid import GridWorld, slip_model
from worlds.layouts import FOUR_ROOMS, G1, G2, START

from ..commands import Command, check_ranges, doc_summary, experiment_main
from ..plots import plot_curves, summary_table
from ..runs import RunFolder, default_run_dir

GOALS = {"G1": G1, "G2": G2}


@dataclass
class OptionLearningConfig:
    """Settings of both parts (defaults take about a minute on 2 cores)."""

    seeds: int = 5
    """Seeds per variant."""
    seed: int = 0
    """First seed."""
    gamma: float = 0.9
    """Discount γ."""
    slip: float = 1 / 3
    """Probability that another move replaces the intended one."""
    intra_goal: Literal["G1", "G2"] = "G1"
    """Goal of part (a)."""
    intra_steps: int = 100_000
    """Random primitive steps of part (a)."""
    eval_every: int = 2_000
    """Steps between error evaluations in part (a)."""
    intra_alpha: float = 1.0
    """Step-size scale of intra-option Q-learning: α_n = intra_alpha · n^(−intra_power)."""
    intra_power: float = 0.8
    """Step-size decay power of intra-option Q-learning."""
    discovery_goal: Literal["G1", "G2"] = "G2"
    """Goal of part (b)."""
    episodes: int = 200
    """SMDP Q-learning episodes of part (b)."""
    alpha: float = 0.125
    """Step size α of SMDP Q-learning."""
    epsilon: float = 0.1
    """Exploration ε of SMDP Q-learning."""
    max_steps: int = 20_000
    """Primitive step limit of an episode."""

    def __post_init__(self):
        for g in (self.intra_goal, self.discovery_goal):
            if g not in GOALS:
                raise ValueError(f"unknown goal {g!r}; choose from {sorted(GOALS)}")
        check_ranges(self, positive=("seeds", "intra_steps", "eval_every", "episodes", "max_steps"),
                     probabilities=("slip", "epsilon"), discounts=("gamma",))


def exact_option_values(goal: str = "G1", slip: float = 1 / 3, gamma: float = 0.9):
    """``(env, mdp, options, Q_O*)`` for the hallway options (``Q = −inf`` where ``s ∉ I_o``)."""
    env = GridWorld(FOUR_ROOMS, start=None, goal=GOALS[goal], slip=slip)
    mdp = TabularMDP.from_env(env)
    options = hallway_options(FOUR_ROOMS)
    models = option_models(mdp, options, gamma)
    V, _ = smdp_value_iteration(models, mdp.terminal, tol=1e-14)
    return env, mdp, options, models.q_values(V)


def value_errors(q: np.ndarray, q_star: np.ndarray, terminal: np.ndarray) -> tuple[float, float]:
    """``(RMS, max)`` of ``q − Q_O*`` over the pairs ``s ∈ I_o``, ``s`` not terminal."""
    ok = np.isfinite(q_star) & ~terminal[:, None]
    err = q[ok] - q_star[ok]
    return float(np.sqrt(np.mean(err ** 2))), float(np.abs(err).max())


def intra_option_value_error(steps: int = 200_000, seed: int = 0, goal: str = "G1", slip: float = 1 / 3,
                             gamma: float = 0.9, alpha: float = 1.0, power: float = 0.8,
                             metric: str = "rms") -> float:
    """Final error of intra-option Q-learning from random primitive actions vs the exact ``Q_O*``.

    Set-up of part (a): four rooms, hallway options, ``steps`` uniformly random
    primitive actions from uniformly random starts, ``α_n = alpha · n^(−power)``.
    ``metric="rms"``: root-mean-square of ``Q(s, o) − Q_O*(s, o)`` over every
    ``s ∈ I_o`` except the goal (``Q`` values lie in [0, 1]); ``"max"``: the largest
    absolute error.  With the defaults the RMS is about 0.013.
    """
    if metric not in ("rms", "max"):
        raise ValueError(f"metric must be 'rms' or 'max', got {metric!r}")
    env, mdp, options, q_star = exact_option_values(goal, slip, gamma)
    learner = IntraOptionQLearning(options, 4, alpha=alpha, power=power, seed=seed)
    learner.learn_from_behaviour(env, steps, gamma=gamma, seed=seed)
    rms, worst = value_errors(learner.q, q_star, mdp.terminal)
    return rms if metric == "rms" else worst


# --------------------------------------------------------------------------- (a) intra-option learning
def intra_run(config: OptionLearningConfig, seed: int) -> list[dict]:
    """Error of intra-option Q-learning every ``eval_every`` random steps (one seed)."""
    env, mdp, options, q_star = exact_option_values(config.intra_goal, config.slip, config.gamma)
    learner = IntraOptionQLearning(options, 4, alpha=config.intra_alpha, power=config.intra_power, seed=seed)
    rows = []

    def record(step, learner):
        rms, worst = value_errors(learner.q, q_star, mdp.terminal)
        rows.append({"seed": seed, "step": step, "rms_error": rms, "max_error": worst})

    learner.learn_from_behaviour(env, config.intra_steps, gamma=config.gamma, seed=seed, callback=record,
                                 callback_every=config.eval_every)
    return rows


# --------------------------------------------------------------------------- (b) discovery
def option_sets(env: GridWorld) -> tuple[dict[str, list], list[int]]:
    """A, H, D, A+H, A+D as tabular options, and the discovered subgoal cells.

    The discovered options are trained on the world's goal-free dynamics (the same
    moves, nothing absorbing), so they do not depend on where the goal is.
    """
    n = env.n_cells
    prims = primitive_options(n, 4)
    hall = hallway_options(FOUR_ROOMS)
    free = slip_model(env.next_state, np.zeros(n, bool), env.slip)
    subgoals, disc = discover_options(free, FOUR_ROOMS, k=len(FOUR_ROOMS.hallways))
    return {"A": prims, "H": hall, "D": disc, "A+H": prims + hall, "A+D": prims + disc}, subgoals


def planning(config: OptionLearningConfig) -> list[dict]:
    """Sweeps of SMDP value iteration to 1% of the fixed point with each option set."""
    rows = []
    for slip in sorted({0.0, config.slip}):
        for goal in GOALS:
            env = GridWorld(FOUR_ROOMS, goal=GOALS[goal], slip=slip)
            mdp = TabularMDP.from_env(env)
            sets, _ = option_sets(env)
            for name, opts in sets.items():
                V, history = smdp_value_iteration(option_models(mdp, opts, config.gamma), mdp.terminal, tol=1e-13)
                rows.append({"slip": round(slip, 6), "goal": goal, "options": name,
                             "sweeps_to_1pct": iterations_to_accuracy(history, V, rel=0.01),
                             "v_start": float(V[env.start])})
    return rows


def discovery_run(config: OptionLearningConfig, variant: str, seed: int) -> list[dict]:
    """Steps per episode of SMDP Q-learning with option set ``variant`` (one seed)."""
    world = GridWorld(FOUR_ROOMS, start=START, goal=GOALS[config.discovery_goal], slip=config.slip)
    sets, _ = option_sets(world)
    options = sets[variant]
    learner = QLearning(world.n_cells, len(options), alpha=config.alpha, epsilon=config.epsilon, seed=seed)
    learner.learn(OptionsEnv(world, options, config.gamma, max_steps=config.max_steps), total_episodes=config.episodes)
    return [{"variant": variant, "seed": seed, "episode": e, "steps": int(h["steps"])}
            for e, h in enumerate(learner.episode_stats)]


# --------------------------------------------------------------------------- (c) interruption
def interruption(config: OptionLearningConfig) -> list[dict]:
    """Exact V(start) with and without interruption, hallway options, each goal and move rule."""
    rows = []
    for slip in sorted({0.0, config.slip}):
        for goal in GOALS:
            env = GridWorld(FOUR_ROOMS, goal=GOALS[goal], slip=slip)
            mdp = TabularMDP.from_env(env)
            options = hallway_options(FOUR_ROOMS)
            models = option_models(mdp, options, config.gamma)
            V, _ = smdp_value_iteration(models, mdp.terminal, tol=1e-14)
            V_int = interruption_values(mdp, options, models.q_values(V), config.gamma)
            rows.append({"slip": round(slip, 6), "goal": goal, "v_smdp": float(V[env.start]),
                         "v_interrupted": float(V_int[env.start]), "states_improved": int((V_int > V + 1e-9).sum())})
    return rows


# --------------------------------------------------------------------------- driver
def run(config: OptionLearningConfig | None = None, run_dir: str | os.PathLike | None = None,
        progress: bool = True, *, tensorboard: bool = True) -> dict:
    """Run (a) and (b) into ``run_dir`` (resuming what is already there); return a summary."""
    config = config or OptionLearningConfig()
    run_dir = Path(run_dir or default_run_dir("option-learning"))
    t0 = time.perf_counter()
    seeds = [config.seed + i for i in range(config.seeds)]
    summary: dict = {"run_dir": str(run_dir)}

    # (a)
    intra = RunFolder(run_dir / "intra", config, tensorboard=tensorboard)
    n_evals = config.intra_steps // config.eval_every
    done = intra.prune_incomplete(("seed",), n_evals)
    for seed in tqdm([s for s in seeds if (s,) not in done], desc="intra-option Q-learning", disable=not progress):
        intra.log_many(intra_run(config, seed))
    rows = intra.rows()
    steps = np.array(sorted({r["step"] for r in rows}))
    curves = {m: np.array([[r[m] for r in rows if r["seed"] == s] for s in seeds]) for m in ("rms_error", "max_error")}
    plot_curves({"RMS error": curves["rms_error"], "max error": curves["max_error"]},
                intra.plot_path("intra_error"), xlabel="random primitive steps (behaviour policy)",
                ylabel="|Q − Q_O*| (log scale)", smooth=None,
                title=f"Intra-option Q-learning, goal {config.intra_goal}, random behaviour", logy=True, x=steps)
    summary["intra"] = {"steps": int(steps[-1]), "rms_error": float(curves["rms_error"][:, -1].mean()),
                        "max_error": float(curves["max_error"][:, -1].mean())}
    intra.close()

    # (b)
    disc = RunFolder(run_dir / "discovery", config, tensorboard=tensorboard)
    plan = planning(config)
    summary["planning"] = plan
    env = GridWorld(FOUR_ROOMS, goal=GOALS[config.discovery_goal], slip=config.slip)
    _, subgoals = option_sets(env)
    summary["subgoals"] = [FOUR_ROOMS.cells[s] for s in subgoals]
    variants = ("A", "A+H", "A+D")
    variant_names = {"A": "primitives (A)", "A+H": "primitives + hallway options (A+H)",
                     "A+D": "primitives + discovered options (A+D)"}
    done = disc.prune_incomplete(("variant", "seed"), config.episodes)
    jobs = [(v, s) for v in variants for s in seeds if (v, s) not in done]
    for v, s in tqdm(jobs, desc="SMDP Q-learning", disable=not progress):
        disc.log_many(discovery_run(config, v, s))
    rows = disc.rows()
    learning = {}
    for v in variants:
        arr = np.zeros((len(seeds), config.episodes))
        for r in rows:
            if r["variant"] == v:
                arr[seeds.index(r["seed"]), r["episode"]] = r["steps"]
        learning[v] = arr
    plot_curves({variant_names[v]: a for v, a in learning.items()}, disc.plot_path("discovery_learning"),
                xlabel="episode", ylabel="steps per episode (log scale)", logy=True,
                title=f"SMDP Q-learning, goal {config.discovery_goal}: discovered vs hallway options")
    window = max(1, config.episodes // 10)
    summary["learning"] = {v: {"first_10": float(a[:, :10].mean()), "last_10pct": float(a[:, -window:].mean())}
                           for v, a in learning.items()}
    table = summary_table({v: a[:, :window].mean(axis=1) for v, a in learning.items()},
                          metric=f"steps per episode, first {window} episodes")
    disc.close()
    summary["interruption"] = interruption(config)
    (run_dir / "summary.md").write_text(_summary_text(summary, table), encoding="utf-8")
    summary["seconds"] = time.perf_counter() - t0
    return summary


def _summary_text(summary: dict, table: str) -> str:
    a = summary["intra"]
    lines = ["# Option learning", "",
             "## (a) Intra-option Q-learning from random primitive actions", "",
             f"After {a['steps']} steps, hallway options never executed: RMS error {a['rms_error']:.4f}, "
             f"max error {a['max_error']:.4f} against the exact Q_O* (mean over seeds).", "",
             "## (b) Discovered options", "",
             f"Subgoals (betweenness, 2-step suppression): {summary['subgoals']}", "",
             "| moves | goal | options | sweeps to 1% | V(start) |", "|---|---|---|---|---|"]
    for r in summary["planning"]:
        moves = "deterministic" if r["slip"] == 0 else f"slip {r['slip']:.3f}"
        lines.append(f"| {moves} | {r['goal']} | {r['options']} | {r['sweeps_to_1pct']} | {r['v_start']:.4f} |")
    lines += ["", "SMDP Q-learning:", "", table, "",
              "## (c) Interruption, hallway options", "",
              "| moves | goal | V(start) SMDP-optimal | V(start) interrupted | states improved |", "|---|---|---|---|---|"]
    for r in summary["interruption"]:
        moves = "deterministic" if r["slip"] == 0 else f"slip {r['slip']:.3f}"
        lines.append(f"| {moves} | {r['goal']} | {r['v_smdp']:.4f} | {r['v_interrupted']:.4f} | {r['states_improved']} |")
    lines.append("")
    return "\n".join(lines)


@dataclass
class OptionLearningCommand(Command[OptionLearningConfig]):
    """``skillworks option-learning``: the config's flags, ``--out``, ``--quiet``."""


def main(argv: list[str] | None = None) -> int:
    """``skillworks option-learning ...``."""
    return experiment_main("option-learning", OptionLearningCommand, run, argv, doc_summary(__doc__))


if __name__ == "__main__":
    sys.exit(main())
