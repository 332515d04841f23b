"""Option-critic transfer curve on the four rooms (Bacon, Harb & Precup 2017).

Run ``skillworks option-critic`` (``--help`` for the settings).
Per seed: uniform non-goal starts, goal G1 (the east doorway) for ``episodes``
episodes, then the goal moves to a random cell of the lower-right room
(:func:`transfer_goal`) for as many more; γ = 0.99.  Moves (``dynamics``, the rules of
:func:`worlds.grid_model.outcome_table`, failure probability 1/3):

* ``"bacon2017"`` (the default) — the paper's rule (Bacon, Harb & Precup 2017, "The
  option-critic architecture"): the intended move with probability 2/3, else a move to a
  uniformly drawn empty adjacent cell; optimal floor 12.06 steps for G1;
* ``"sutton1999"`` — intended with probability 2/3, else one of the other three moves with
  1/9 each (Sutton, Precup & Singh 1999); floor 15.01;
* ``"published_code"`` — the authors' published four-rooms code: a move into a wall does
  nothing, a successful move is followed with probability 1/3 by an extra move to a uniform
  empty neighbour of the new cell; floor 8.39.

Learners:

* ``OC 4`` / ``OC 8`` — tabular option-critic (:class:`options.critic.TabularOptionCritic`,
  defaults: the paper's learning rates 0.5 / 0.25 / 0.25, ε = 0.01, Q_Ω baseline, temperature 0.1),
  run by :func:`four_rooms_transfer`;
* ``AC-PG`` — the primitive actor-critic: the same learner with one option (its
  termination then has no effect: ``U(s′) = Q_Ω(s′)``, so the critic is TD on
  ``V = Q_Ω`` and ``Q_U``, and the actor is ``θ += α (e_a − π)(Q_U(s, a) − V(s))``);
* ``SARSA(0)`` — :class:`options.learners.SARSA` over the four primitive actions
  (α = 0.5, ε = 0.01): ``Q(s, a) += α (r + γ Q(s′, a′) − Q(s, a))``.

The option-critic learners take ``deliberation_cost`` (η, Harb, Bacon, Klissarov &
Precup 2018, "When waiting is not an option: learning options with a deliberation
cost") and ``termination_reg`` (ξ, Bacon et al. 2017) from the config.  The
option-duration study runs ``OC 4`` once per seed for each η of ``duration_costs``
and records the mean option duration, primitive steps per option execution
``Σ steps / Σ decisions`` (decisions = 1 + switches) over the last 100 episodes.

The optimal floor (value iteration: ``T(s) = 1 + min_a Σ_s′ P(s′|s, a) T(s′)``,
mean over starts of the optimal expected steps to the goal in force,
:func:`options.critic.mean_floor`) is drawn as its own curve.  The run folder holds
``config.json``, ``metrics.csv`` (one row per episode: steps and option decisions,
written seed by seed, so an interrupted run resumes), ``transfer.png``,
``durations.png`` (mean option duration per block of ``smooth`` episodes, one curve
per η), ``durations.json`` (those blocks and the last-100 durations per seed)
and ``summary.md``.
"""

from __future__ import annotations

import os
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

import numpy as np
from tqdm.auto import tqdm

from worlds.validation import check, choice

from options.critic import OptionCriticConfig, TabularOptionCritic, mean_floor
from options.critic.checks import check_deliberation_cost
from options.env import OptionsEnv
from options.learners import SARSA
from options.option import Option
from worlds.grid import GridWorld
from worlds.grid_model import DYNAMICS
from worlds.layout import Layout
from worlds.layouts import FOUR_ROOMS, G1, G2

from ..commands import Command, check_ranges, doc_summary, experiment_main

__all__ = ["transfer_goals", "transfer_goal", "TransferRun", "four_rooms_transfer", "VARIANTS", "DYNAMICS",
           "Dynamics", "four_rooms", "option_durations", "duration_label", "plot_durations",
           "TransferConfig", "run_seed", "smooth", "run", "main"]

VARIANTS = ("OC 4", "OC 8", "AC-PG", "SARSA(0)")
Dynamics = Literal["sutton1999", "bacon2017", "published_code"]
"""The move rules of :data:`worlds.grid_model.DYNAMICS`; ``"bacon2017"`` is the experiment's default."""


def four_rooms(goal, dynamics: Dynamics = "bacon2017") -> GridWorld:
    """The four rooms with uniform non-goal starts, ``goal`` and the move rule ``dynamics`` (slip 1/3)."""
    return GridWorld(start=None, goal=goal, dynamics=dynamics)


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
    """One seed of the transfer experiment: per-episode ``steps`` and ``switches`` (option decisions are
    ``1 + switches``), the new ``goal``, both floors and the learner's wall-clock ``seconds``."""

    steps: np.ndarray
    switches: np.ndarray
    goal: tuple[int, int]
    floor_before: float
    floor_after: float
    seconds: float


def four_rooms_transfer(config: OptionCriticConfig, n_before: int = 1000, n_after: int = 1000,
                        progress_bar: bool = False, dynamics: Dynamics = "bacon2017") -> TransferRun:
    """Bacon et al.'s set-up: four rooms, uniform non-goal starts, goal ``G1`` (east doorway) for
    ``n_before`` episodes, then the cell :func:`transfer_goal` of the config's seed for ``n_after``,
    moves by the rule ``dynamics`` (:func:`four_rooms`).

    Floors: :func:`options.critic.mean_floor` of both goals under the same rule.
    """
    goal = transfer_goal(0 if config.seed is None else config.seed)
    env_a, env_b = four_rooms(G1, dynamics), four_rooms(goal, dynamics)
    oc = TabularOptionCritic(env_a, config)
    t0 = time.perf_counter()
    oc.learn(env_a, total_episodes=n_before, progress_bar=progress_bar)
    oc.learn(env_b, total_episodes=n_after, progress_bar=progress_bar)
    seconds = time.perf_counter() - t0
    return TransferRun(np.array([h["steps"] for h in oc.episode_stats]),
                       np.array([h["switches"] for h in oc.episode_stats]),
                       goal, mean_floor(env_a), mean_floor(env_b), seconds)


def option_durations(steps: np.ndarray, decisions: np.ndarray, window: slice | None = None) -> np.ndarray:
    """Per seed, the mean option duration ``Σ_e steps[e] / Σ_e decisions[e]`` over the episodes
    ``window`` (default: the last 100) of ``[seeds, episodes]`` arrays."""
    steps, decisions = np.atleast_2d(steps), np.atleast_2d(decisions)
    window = slice(-100, None) if window is None else window
    return steps[:, window].sum(axis=1) / decisions[:, window].sum(axis=1)


def duration_label(deliberation_cost: float) -> str:
    """The name of the ``OC 4`` run with deliberation cost η in the duration study."""
    return f"OC 4, η = {deliberation_cost:g}"


def plot_durations(durations: dict[str, np.ndarray], path: str | os.PathLike, block: int,
                   title: str | None = None) -> Path:
    """Draw ``durations[label]`` (``[seeds, blocks]``: mean option duration of each block of ``block``
    episodes, :func:`option_durations`) against the episode, one curve per deliberation cost; save a PNG."""
    from skillworks.plots import plot_curves

    n = len(next(iter(durations.values()))[0])
    return plot_curves({k: np.asarray(v, float) for k, v in durations.items()}, path, xlabel="episode",
                       ylabel="primitive steps per option", smooth=None,
                       x=block * np.arange(1, n + 1), title=title or "Option durations with a deliberation cost η")


# ======================================================================== the experiment: four learners, a run folder
@dataclass
class TransferConfig:
    """Settings of the transfer experiment."""

    variants: tuple[Literal["OC 4", "OC 8", "AC-PG", "SARSA(0)"], ...] = VARIANTS
    """Learners: option-critic with 4 or 8 options, one option (actor-critic), SARSA(0) on primitives."""
    dynamics: Dynamics = "bacon2017"
    """Move rule: the paper's (bacon2017), Sutton et al. 1999's (sutton1999) or the published code's."""
    deliberation_cost: float = 0.0
    """Deliberation cost η of the option-critic learners (a cost per option termination)."""
    termination_reg: float = 0.0
    """Termination regulariser ξ of the option-critic learners (added to the termination advantage)."""
    duration_costs: tuple[float, ...] = (0.0, 0.01, 0.02)
    """Deliberation costs η of the option-duration study (OC 4, every seed; empty: no study)."""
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
        check(self.dynamics, choice(*DYNAMICS), "dynamics")
        self.deliberation_cost = check_deliberation_cost(self.deliberation_cost)
        self.duration_costs = tuple(check_deliberation_cost(c) for c in self.duration_costs)
        if not np.isfinite(self.termination_reg):
            raise ValueError(f"termination_reg must be finite, got {self.termination_reg!r}")
        if self.episodes < 100:
            raise ValueError(f"episodes must be at least 100 (the summary averages the last 100), got {self.episodes}")


def run_seed(config: TransferConfig, variant: str, seed: int,
             deliberation_cost: float | None = None) -> tuple[list[int], list[int]]:
    """Steps and option decisions per episode of one learner over both phases.

    The option-critic learners use the config's ``termination_reg`` and ``deliberation_cost``
    (or ``deliberation_cost`` when given).  SARSA learns on the worlds wrapped with one-step
    primitive options (one decision per step); the protocol seeds only a learner's first reset
    (``seed``), so the second world is seeded here with ``seed + 1``.
    """
    if variant != "SARSA(0)":
        n_options = {"OC 4": 4, "OC 8": 8, "AC-PG": 1}[variant]
        eta = config.deliberation_cost if deliberation_cost is None else deliberation_cost
        oc_config = OptionCriticConfig(n_options=n_options, gamma=config.gamma, max_steps=config.max_steps,
                                       termination_reg=config.termination_reg, deliberation_cost=eta, seed=seed)
        result = four_rooms_transfer(oc_config, config.episodes, config.episodes, dynamics=config.dynamics)
        return [int(s) for s in result.steps], [int(w) + 1 for w in result.switches]
    actions = [Option.primitive(a) for a in range(4)]
    worlds = [OptionsEnv(four_rooms(g, config.dynamics), actions, config.gamma, max_steps=config.max_steps)
              for g in (G1, transfer_goal(seed))]
    worlds[1].reset(seed=seed + 1)
    sarsa = SARSA(worlds[0].env.n_cells, 4, alpha=config.sarsa_alpha, epsilon=config.sarsa_epsilon, seed=seed)
    for world in worlds:
        sarsa.learn(world, total_episodes=config.episodes)
    return [int(h["steps"]) for h in sarsa.episode_stats], [int(h["decisions"]) for h in sarsa.episode_stats]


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
    study = {duration_label(eta): eta for eta in config.duration_costs}
    jobs = [(v, s, None) for v in config.variants for s in seeds if (v, s) not in done]
    jobs += [(label, s, eta) for label, eta in study.items() for s in seeds if (label, s) not in done]
    for label, seed, eta in tqdm(jobs, desc="transfer runs", disable=not progress):
        steps, decisions = run_seed(config, "OC 4" if eta is not None else label, seed, eta)
        folder.log_many([{"variant": label, "seed": seed, "episode": e, "steps": s, "decisions": d}
                         for e, (s, d) in enumerate(zip(steps, decisions, strict=True))])

    curves = {v: np.zeros((len(seeds), n)) for v in (*config.variants, *study)}
    choices = {v: np.ones((len(seeds), n)) for v in curves}
    for r in folder.rows():
        if r["variant"] in curves and r["seed"] in seeds:
            curves[r["variant"]][seeds.index(r["seed"]), r["episode"]] = r["steps"]
            choices[r["variant"]][seeds.index(r["seed"]), r["episode"]] = r["decisions"]
    floor_a = mean_floor(four_rooms(G1, config.dynamics))
    floors = np.array([[floor_a] * config.episodes + [mean_floor(four_rooms(transfer_goal(s), config.dynamics))]
                       * config.episodes for s in seeds])
    durations = _duration_study(config, {k: curves.pop(k) for k in study}, {k: choices[k] for k in study},
                                study, run_dir)
    if curves:
        plot_curves(curves, run_dir / "transfer.png", xlabel="episode", ylabel="steps per episode (log scale)",
                    logy=True, smooth=config.smooth, references={"optimal floor (mean over start states)": floors},
                    title=f"Four rooms transfer ({config.dynamics} moves): the goal moves after episode "
                          f"{config.episodes}")

    e = config.episodes
    windows = {"before the move (last 100)": slice(e - 100, e), "after the move (last 100)": slice(n - 100, n)}
    summary: dict = {"run_dir": str(run_dir), "floor_before": floor_a, "floor_after": float(floors[:, -1].mean())}
    tables = []
    for label, window in windows.items():
        finals = {v: c[:, window].mean(axis=1) for v, c in curves.items()}
        finals["optimal floor"] = floors[:, window].mean(axis=1)
        tables.append(f"### {label}\n\n" + summary_table(finals, metric="steps per episode"))
        summary[label] = {v: float(x.mean()) for v, x in finals.items()}
    if durations:
        tables.append("### mean option duration, last 100 episodes (primitive steps per option)\n\n"
                      + summary_table(durations, metric="steps per option"))
        summary["option duration (last 100)"] = {k: float(x.mean()) for k, x in durations.items()}
    text = (f"# Option-critic transfer, four rooms ({config.dynamics} moves)\n\n" + "\n\n".join(tables)
            + f"\n\nnew goals: {[transfer_goal(s) for s in seeds]}\n")
    (run_dir / "summary.md").write_text(text, encoding="utf-8")
    summary["seconds"] = time.perf_counter() - t0
    folder.close()
    return summary


def _duration_study(config: TransferConfig, steps: dict[str, np.ndarray], decisions: dict[str, np.ndarray],
                    study: dict[str, float], run_dir: Path) -> dict[str, np.ndarray]:
    """``durations.json`` and ``durations.png`` of the duration study; per label the last-100 durations per seed."""
    import json

    if not study:
        return {}
    block = config.smooth
    n_blocks = steps[next(iter(study))].shape[1] // block
    blocks = {k: np.stack([option_durations(steps[k], decisions[k], slice(b * block, (b + 1) * block))
                           for b in range(n_blocks)], axis=1) for k in study}
    last = {k: option_durations(steps[k], decisions[k]) for k in study}
    record = {"dynamics": config.dynamics, "episodes": 2 * config.episodes, "block": block,
              "costs": {k: eta for k, eta in study.items()},
              "blocks": {k: np.round(v, 4).tolist() for k, v in blocks.items()},
              "last_100": {k: np.round(v, 4).tolist() for k, v in last.items()}}
    (run_dir / "durations.json").write_text(json.dumps(record, indent=1, ensure_ascii=False) + "\n", encoding="utf-8")
    seeds = len(last[next(iter(study))])
    plot_durations(blocks, run_dir / "durations.png", block,
                   title=f"Option durations, four rooms ({config.dynamics} moves), OC 4, {seeds} seeds")
    return last


@dataclass
class TransferCommand(Command[TransferConfig]):
    """``skillworks option-critic``: the config's flags, ``--out``, ``--quiet``."""


def main(argv: list[str] | None = None) -> int:
    """``skillworks option-critic ...``."""
    return experiment_main("option-critic", TransferCommand, run, argv, doc_summary(__doc__))


if __name__ == "__main__":
    raise SystemExit(main())
