"""The hallway experiment on physics: continuous hallway skills as options in the pymunk four rooms.

Run ``skillworks hallway --world continuous`` (``--help`` for the flags).

1. **Skills.**  One skill per (room, hallway of that room) — the eight hallway
   options of Sutton, Precup & Singh (1999) — of one of two kinds, ``dmp`` (a DMP
   imitated from planner paths, refined by CEM) or ``stable_linear`` (a structured
   linear policy trained by CEM); see :mod:`skillworks.tasks.hallway.skill_training`.
   ``--train`` retrains them into the run folder (``<run>/skills/``); otherwise the
   shipped skills (``skills/trained/four_rooms/``) are loaded, or those of a folder
   given with ``--skills-from``.

2. **Options.**  ``Option.from_skill(skill, initiation, termination, time_limit)``
   with :func:`options.regions.hallway_regions` (:func:`options.room_options.skill_hallway_options`):
   initiation = the room or its other hallway; termination = the target hallway reached,
   or the room left; time limit 60 steps.

3. **High level.**  On :class:`options.env.OptionsEnv` (random start anywhere, or
   the paper's upper-left corner with ``--start corner``;
   goal G1 = the east hallway — or G2 in the lower-right room with ``--goal G2``,
   which adds a goal option — +1 there, γ = 0.99): SMDP Q-learning over the
   room/hallway abstraction (``smdp_q``), linear SMDP Q-learning on RBF features
   of the position (``linear_q``), and REINFORCE over options with a Monte-Carlo
   baseline (``pg``).  After ``episodes`` learning episodes the greedy policy is
   evaluated on ``eval_episodes`` fresh episodes.

The run folder gets ``config.json``, ``metrics.csv`` (one row per learning
episode), ``skills.csv`` (per-skill success), ``learning.png``, ``solved.gif``
and ``summary.md``.
"""

from __future__ import annotations

import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

import numpy as np
from tqdm.auto import tqdm

from options.abstraction import RBFFeatures, RoomAbstraction
from options.env import OptionsEnv
from options.smdp import evaluate
from options.gradient import OptionPolicyGradient
from options.room_options import goal_option, skill_hallway_options
from options.learners import LinearQLearning, QLearning
from options.option import Option
from options.core.values import MonteCarlo, Tabular
from skillworks.tasks.hallway.skills import SKILL_KINDS, imitated_dmp, load_hallway_skills
from skills.velocity import velocity_skill
from worlds.four_rooms import FourRoomsEnv
from worlds.layout import Cell, Layout
from worlds.layouts import FOUR_ROOMS, G1, G2, START

from skillworks.commands import Command, check_ranges, doc_summary, experiment_main
from skillworks.plots import plot_curves, summary_table
from skillworks.runs import RunFolder, default_run_dir
from skillworks.tasks.hallway.skill_training import train_skills

GOALS = {"G1": G1, "G2": G2}
STARTS = {"random": None, "corner": START}
"""Episode starts: a uniformly random free cell (jittered), or the paper's upper-left corner."""
LEARNERS = ("smdp_q", "linear_q", "pg")


@dataclass
class ContinuousConfig:
    """Settings of the continuous hallway experiment (defaults: shipped skills, 3 seeds, ~1 min on 2 cores)."""

    skills: Literal["dmp", "stable_linear"] = "dmp"
    """Skill kind behind the options."""
    train: bool = False
    """Retrain the skills (into <run>/skills/) instead of loading them."""
    skills_from: str | None = None
    """Folder of trained skills to load (default: the shipped ones)."""
    goal: Literal["G1", "G2"] = "G1"
    """G1: the east hallway; G2: mid lower-right room (adds a goal option)."""
    start: Literal["random", "corner"] = "random"
    """random: any free cell; corner: the paper's start in the upper-left room."""
    seeds: int = 3
    """Seeds per high-level learner."""
    seed: int = 0
    """First seed (and the seed of skill training)."""
    episodes: int = 100
    """High-level learning episodes."""
    eval_episodes: int = 50
    """Greedy evaluation episodes after learning."""
    learners: tuple[Literal["smdp_q", "linear_q", "pg"], ...] = LEARNERS
    """High-level learners: SMDP Q-learning, linear SMDP Q-learning on RBF features, REINFORCE over options."""
    gamma: float = 0.99
    """Discount γ."""
    alpha: float = 0.25
    """Step size of the Q-learners."""
    epsilon: float = 0.1
    """Exploration ε."""
    time_limit: int = 60
    """Time limit of an option (primitive steps)."""
    max_episode_steps: int = 500
    """Primitive step limit of an episode."""
    es_generations: int = 4
    """CEM generations per skill (--train)."""
    es_popsize: int = 8
    """CEM population size (--train)."""
    train_starts: int = 10
    """Start states per CEM evaluation (--train)."""
    heldout_starts: int = 200
    """Held-out start states measuring each trained skill (--train)."""
    gif: bool = True
    """Write a GIF of a solved episode."""

    def __post_init__(self):
        self.learners = tuple(self.learners)
        if self.goal not in GOALS:
            raise ValueError(f"unknown goal {self.goal!r}; choose from {sorted(GOALS)}")
        if self.start not in STARTS:
            raise ValueError(f"unknown start {self.start!r}; choose from {list(STARTS)}")
        if self.skills not in SKILL_KINDS:
            raise ValueError(f"unknown skill kind {self.skills!r}; choose from {list(SKILL_KINDS)}")
        for name in self.learners:
            if name not in LEARNERS:
                raise ValueError(f"unknown learner {name!r}; choose from {list(LEARNERS)}")
        check_ranges(self, positive=("seeds", "episodes", "eval_episodes", "time_limit", "es_popsize",
                                     "train_starts", "heldout_starts", "max_episode_steps"),
                     non_negative=("es_generations",), probabilities=("epsilon",), discounts=("gamma",))
        if self.train and self.skills_from is not None:
            raise ValueError("--train writes the skills into the run folder; it takes no --skills-from")


# ---------------------------------------------------------------- options
def make_options(skills: list, layout: Layout = FOUR_ROOMS, time_limit: int = 60,
                 goal: Cell | None = None) -> list[Option]:
    """The eight continuous hallway options around ``skills`` (ordered as :func:`hallway_regions`).

    A ``goal`` inside a room (not a hallway, e.g. G2) adds a ninth option that the
    hallway options cannot replace: a DMP imitated from planner paths to the goal
    cell (no env step), initiation = the goal's room or its hallways, termination =
    the goal cell (the episode ends there) or away from the room.
    """
    options = skill_hallway_options([velocity_skill(s) for s in skills], layout, time_limit)
    if goal is not None and layout.room_of(goal) is not None:
        dmp = imitated_dmp(layout, layout.room_of(goal), goal, np.random.default_rng(0))
        options.append(goal_option(velocity_skill(dmp), layout, goal, time_limit))
    return options


# ---------------------------------------------------------------- the high level
def make_learner(name: str, config: ContinuousConfig, options: list[Option], seed: int,
                 render_mode: str | None = None) -> tuple[OptionsEnv, Any]:
    """An OptionsEnv over the four rooms with the observation the learner needs, and the learner."""
    world = FourRoomsEnv(goal=GOALS[config.goal], start=STARTS[config.start],
                         max_episode_steps=config.max_episode_steps, render_mode=render_mode)
    rooms = RoomAbstraction(FOUR_ROOMS)
    n = len(options)
    if name == "smdp_q":
        env = OptionsEnv(world, options, config.gamma, observation=rooms)
        learner = QLearning(rooms.n_states, n, alpha=config.alpha, epsilon=config.epsilon, seed=seed)
    elif name == "linear_q":
        rbf = RBFFeatures(FOUR_ROOMS, sigma=1.0)
        env = OptionsEnv(world, options, config.gamma, observation=rbf)
        learner = LinearQLearning(np.asarray, rbf.n_features, n, alpha=config.alpha, epsilon=config.epsilon,
                                  seed=seed)
    elif name == "pg":
        env = OptionsEnv(world, options, config.gamma, observation=rooms)
        learner = OptionPolicyGradient(n, n_states=rooms.n_states, alpha=0.5, seed=seed,
                                       baseline=MonteCarlo(Tabular(rooms.n_states), alpha=0.1))
    else:
        raise ValueError(f"unknown learner {name!r}; choose from {list(LEARNERS)}")
    return env, learner


def learn_and_evaluate(name: str, config: ContinuousConfig, options: list[Option], seed: int,
                       progress: bool = False) -> dict:
    """``episodes`` of learning, then ``eval_episodes`` greedy episodes; per-episode rows and the success rate."""
    env, learner = make_learner(name, config, options, seed)
    hist = learner.learn(env, total_episodes=config.episodes, progress_bar=progress).episode_stats
    evals = evaluate(learner, env, config.eval_episodes, deterministic=True, seed=seed + 10_000)
    return {"learner": name, "seed": seed, "history": hist, "learner_object": learner,
            "eval_success": float(np.mean([e["success"] for e in evals])),
            "eval_steps": float(np.mean([e["steps"] for e in evals])),
            "learning_steps": int(sum(h["steps"] for h in hist))}


def record_solved_episode(config: ContinuousConfig, options: list[Option], learner: Any, name: str,
                          path: Path, seed: int) -> dict:
    """Greedy episode from the paper's start (upper-left corner), the running option's name on every frame; a GIF."""
    from worlds.render import write_video

    env, _ = make_learner(name, config, options, seed, render_mode="rgb_array")
    world = env.env
    frames = []

    class _Grab:
        def __init__(self, inner):
            self.inner = inner
            self.observation_space, self.action_space = inner.observation_space, inner.action_space

        def reset(self, **kw):
            out = self.inner.reset(**kw)
            frames.append(self.inner.render())
            return out

        def step(self, a):
            out = self.inner.step(a)
            frames.append(self.inner.render())
            return out

    env.env = _Grab(world)
    for attempt in range(20):
        frames.clear()
        obs, info = env.reset(seed=seed + attempt, options={"start": START})
        done = False
        while not done:
            a, _ = learner.predict(obs, deterministic=True, action_masks=info["action_mask"])
            world.set_overlay(text=options[a].name)
            obs, r, term, trunc, info = env.step(a)
            done = term or trunc
        if term:
            break
    write_video(frames, path, fps=15)
    return {"frames": len(frames), "solved": bool(term), "path": str(path)}


def run(config: ContinuousConfig | None = None, run_dir: str | Path | None = None, progress: bool = True,
        *, tensorboard: bool = True) -> dict:
    """Skills (load or train), options, the high-level learners over seeds; write the run folder."""
    config = config or ContinuousConfig()
    run_dir = Path(run_dir or default_run_dir("hallway"))
    folder = RunFolder(run_dir, config, tensorboard=tensorboard)
    t0 = time.perf_counter()
    if config.train:
        skills, records = train_skills(config, directory=run_dir / "skills", progress=progress)
        skill_steps = int(sum(r["training_steps"] for r in records))
    else:
        skills, meta = load_hallway_skills(config.skills, config.skills_from)
        records, skill_steps = meta["skills"], int(meta["training_steps"])
    with open(run_dir / "skills.csv", "w", encoding="utf-8") as f:
        keys = ["option", "room", "hallway", "fitness_initial", "fitness_final", "refined", "heldout_success",
                "training_steps"]
        f.write(",".join(keys) + "\n")
        for r in records:
            f.write(",".join(str(r[k]) for k in keys) + "\n")
    options = make_options(skills, time_limit=config.time_limit, goal=GOALS[config.goal])

    results = {}
    done = folder.done_keys("learner", "seed")
    bar = tqdm(total=len(config.learners) * config.seeds, desc="high-level learners", disable=not progress)
    for name in config.learners:
        results[name] = []
        for i in range(config.seeds):
            seed = config.seed + i
            res = learn_and_evaluate(name, config, options, seed)
            results[name].append(res)
            if (name, seed) not in done:
                folder.log_many([{"learner": name, "seed": seed, "episode": e, "steps": h["steps"],
                                  "decisions": h["decisions"], "success": int(h["success"])}
                                 for e, h in enumerate(res["history"])])
            bar.update()
    bar.close()

    window = max(1, min(10, config.episodes // 5))          # random starts: smooth over episodes
    curves = {n: np.array([[h["steps"] for h in r["history"]] for r in rs]) for n, rs in results.items()}
    plot_curves(curves, run_dir / "learning.png", xlabel="high-level episode",
                ylabel="primitive steps to the goal (log scale)", smooth=window,
                title=f"Continuous four rooms, {config.skills} hallway options", logy=True)
    finals = {n: np.array([r["eval_success"] for r in rs]) for n, rs in results.items()}
    summary = {"run_dir": str(run_dir), "skills": config.skills, "skill_training_steps": skill_steps,
               "skill_heldout_success": [r["heldout_success"] for r in records],
               "learners": {n: {"eval_success_median": float(np.median(finals[n])),
                                "eval_success": finals[n].tolist(),
                                "eval_steps_mean": float(np.mean([r["eval_steps"] for r in rs])),
                                "learning_steps_median": float(np.median([r["learning_steps"] for r in rs]))}
                            for n, rs in results.items()}}
    if config.gif:
        first = config.learners[0]
        summary["gif"] = record_solved_episode(config, options, results[first][0]["learner_object"], first,
                                               run_dir / "solved.gif", config.seed)
    table = summary_table(finals, metric=f"greedy success over {config.eval_episodes} episodes "
                                        f"after {config.episodes} high-level episodes")
    (run_dir / "summary.md").write_text(_summary_text(summary, records, table), encoding="utf-8")
    summary["seconds"] = time.perf_counter() - t0
    folder.close()
    return summary


def _summary_text(summary: dict, records: list[dict], table: str) -> str:
    lines = [f"# Continuous four rooms: {summary['skills']} hallway options", "",
             f"Skill training: {summary['skill_training_steps']} primitive steps in all.", "",
             "| option | room | hallway | held-out success |", "|---|---|---|---|"]
    lines += [f"| {r['option']} | {r['room']} | {r['hallway']} | {r['heldout_success']:.3f} |" for r in records]
    lines += ["", table, ""]
    for n, s in summary["learners"].items():
        lines.append(f"- {n}: median greedy success {s['eval_success_median']:.3f}, "
                     f"{s['eval_steps_mean']:.1f} primitive steps per evaluation episode, "
                     f"{s['learning_steps_median']:.0f} primitive steps of high-level learning (median)")
    return "\n".join(lines) + "\n"


@dataclass
class ContinuousCommand(Command[ContinuousConfig]):
    """``skillworks hallway --world continuous``: the config's flags, ``--out``, ``--quiet``."""

    world: Literal["grid", "continuous"] = "continuous"
    """grid: the tabular replication (its own flags); continuous: this experiment."""


def main(argv: list[str] | None = None) -> int:
    """``skillworks hallway --world continuous ...``."""
    return experiment_main("hallway", ContinuousCommand, run, argv, doc_summary(__doc__))


if __name__ == "__main__":
    sys.exit(main())
