"""The kitchen-cleaning robot: ES-trained skills as options, a high level that learns which to run.

Run ``skillworks kitchen`` (``--help`` for the flags).

1. **Skills** (:mod:`skillworks.tasks.kitchen.skills`), one per block and kind, parameterised by
   the option's block and its target:

   * with the gripper (default, ``--mode grip``): *approach* the block until
     touching it, *grasp* it, *carry* it along its route to the target, *place*
     it (release);
   * without (``--mode push``): *approach* the push pose behind the block
     relative to its route to the target, then *push* it along that route.

   The gains of each kind are tuned by CEM (``--train``, written to the run folder's
   ``checkpoints/``) on the skill's own subgoal from sampled start states; otherwise
   the shipped ones (``skills/trained/kitchen_<mode>_<skill>.npz``) are loaded, or
   those of a folder given with ``--skills-from``.  Every skill's success rate is
   measured from held-out starts.

2. **Options** (:func:`skillworks.tasks.kitchen.options.kitchen_options`): ``Option.from_skill`` with
   initiation = "block ``i`` is not in its target and the agent can reach it" and
   termination = its subgoal, contact lost, or the time limit;
   :func:`skillworks.tasks.kitchen.options.clear_counter` is an option whose policy returns these
   options (options calling options).

3. **High level**: SMDP Q-learning (``--learner smdp_q``) or REINFORCE over
   options with a Monte-Carlo baseline (``--learner pg``) on
   :class:`skillworks.tasks.kitchen.options.BlockStatus` (which blocks are in their targets × where
   the agent is) over the per-block options, through :class:`options.env.OptionsEnv`
   with initiation masks; the greedy policy is evaluated on fresh kitchens every
   ``eval_every`` episodes.

The run folder gets ``config.json``, ``metrics.csv`` (one row per learning
episode and seed), ``skills.csv``, ``eval.csv``, ``learning.png``,
``cleared.gif`` and ``summary.md``.
"""

from __future__ import annotations

import csv
import json
import os
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal
from collections.abc import Callable

import gymnasium as gym
import numpy as np
from tqdm.auto import tqdm

from options.env import OptionsEnv
from options.smdp import run_decisions
from options.execution import run_option
from options.gradient import OptionPolicyGradient
from skillworks.tasks.kitchen.options import (TIME_LIMITS, KitchenView, clear_counter, high_level_env,
                                              kitchen_options, kitchen_world, push_pose_check)
from options.learners import QLearning
from options.core.values import MonteCarlo, Tabular
from skills import trained
from skillworks.tasks.kitchen.skills import SKILL_SETS, KitchenSkill, load_skills, make_skill, trained_file, trained_kinds
from skills.optimizers import CEM, maximize
from worlds.kitchen import KitchenEnv

from skillworks.commands import Command, check_ranges, doc_summary, experiment_main
from skillworks.plots import plot_curves
from skillworks.runs import CsvLog, RunFolder, default_run_dir

LEARNERS = ("smdp_q", "pg")
"""High-level learners: SMDP Q-learning (ε-greedy) and REINFORCE over options with a Monte-Carlo baseline."""
EPISODE_STEPS = {"grip": 300, "push": 1000}
"""Default episode length per mode: pushing dishes round the counter takes longer than carrying them."""


# ---------------------------------------------------------------- counting primitive steps
class StepCount:
    """A running total of primitive world steps (skill training and learning are both charged to it)."""

    def __init__(self):
        self.steps = 0

    def wrap(self, env: gym.Env) -> gym.Env:
        """``env`` with its ``step`` counted (the same object, its ``step`` replaced)."""
        step = env.step
        counter = self

        def counted(action):
            counter.steps += 1
            return step(action)

        env.step = counted
        return env


# ---------------------------------------------------------------- skill training and evaluation
def _reset_for(env: KitchenEnv, seed: int) -> tuple[np.ndarray, int]:
    """A start for a skill episode: random agent cell and blocks (from ``seed``), and the block to work on."""
    e = env.unwrapped
    rng = np.random.default_rng(seed)
    cells = e.spawn_cells
    start = cells[int(rng.integers(len(cells)))]
    obs, _ = env.reset(seed=int(seed), options={"start": start})
    return obs, int(rng.integers(e.n_blocks))


def skill_episode(mode: str, kind: str, skill: KitchenSkill, env: KitchenEnv, seed: int,
                  skills: dict[str, KitchenSkill], rng: np.random.Generator) -> tuple[bool, int] | None:
    """Run ``skill``'s option from a start of ``seed`` (its earlier skills in ``skills`` lead there).

    Returns ``(reached its subgoal, steps)``; ``None`` when the lead-in failed (no valid start).
    """
    view = KitchenView(env)
    obs, block = _reset_for(env, seed)
    chain = list(SKILL_SETS[mode])
    lead = chain[:chain.index(kind)]
    table = dict(skills) | {kind: skill}
    opts = {o.name: o for o in kitchen_options(env, table, view)}
    for k in lead:
        o = opts[f"{k} block {block}"]
        if not o.initiation(obs):
            return None
        res = run_option(env, obs, o, 1.0, rng)
        obs = res.next_obs
        if res.done:
            return None
    o = opts[f"{kind} block {block}"]
    if not o.initiation(obs):
        return None
    res = run_option(env, obs, o, 1.0, rng)
    steps = res.transition.k
    after = res.next_obs
    reached = {"approach": lambda: view.graspable(after) == block if view.gripper else
               bool(push_pose_check(view, table)(after)[block]),
               "grasp": lambda: view.held(after) == block,
               "carry": lambda: bool(view.done(after)[block]) and view.held(after) == block,
               "place": lambda: bool(view.done(after)[block]) and view.held(after) is None,
               "push": lambda: bool(view.done(after)[block])}[kind]()
    return bool(reached), int(steps)


def evaluate_skill(mode: str, kind: str, skill: KitchenSkill, env: KitchenEnv, seeds, skills: dict[str, KitchenSkill],
                   rng: np.random.Generator) -> dict[str, float]:
    """Success rate and mean steps of a skill's option from the starts of ``seeds`` (failed lead-ins skipped)."""
    out = [r for s in seeds if (r := skill_episode(mode, kind, skill, env, int(s), skills, rng)) is not None]
    ok = np.array([r[0] for r in out], dtype=float)
    steps = np.array([r[1] for r in out], dtype=float)
    return {"success": float(ok.mean()) if ok.size else float("nan"), "steps": float(steps.mean()) if ok.size else
            float("nan"), "starts": len(out)}


def train_skill(mode: str, kind: str, env: KitchenEnv, skills: dict[str, KitchenSkill], starts: int,
                generations: int, popsize: int, seed: int, progress: bool = False) -> tuple[KitchenSkill, Any]:
    """CEM on the gains of ``kind``: maximise ``success − steps/time_limit/4`` averaged over ``starts`` starts."""
    skill = skills[kind]
    rng = np.random.default_rng(seed)
    seeds = [int(s) for s in rng.integers(0, 2 ** 31, size=starts)]
    limit = TIME_LIMITS[kind]

    def score(theta):
        cand = make_skill(mode, kind, env, 0, np.maximum(theta, 0.05))
        r = evaluate_skill(mode, kind, cand, env, seeds, skills, np.random.default_rng(seed))
        return r["success"] - r["steps"] / limit / 4 if r["starts"] else -1.0

    opt = CEM(skill.get_params(), sigma=skill.param_scale(), popsize=popsize, seed=seed)
    result = maximize(score, opt, max_iter=generations, progress=progress)
    return make_skill(mode, kind, env, 0, np.maximum(result.x, 0.05)), result


def train_skills(mode: str, env: gym.Env, starts: int, generations: int, popsize: int, seed: int,
                 progress: bool = True) -> tuple[dict[str, KitchenSkill], dict[str, Any]]:
    """Tune every trained kind of ``mode`` in chain order (each from the skills tuned before it)."""
    skills = {k: make_skill(mode, k, env) for k in SKILL_SETS[mode]}
    log = {}
    for i, kind in enumerate(trained_kinds(mode)):
        skills[kind], result = train_skill(mode, kind, env, skills, starts, generations, popsize, seed + i, progress)
        log[kind] = {"score": float(result.value), "evals": int(result.n_evals), "params": skills[kind].params()}
    return skills, log


def save_skills(mode: str, skills: dict[str, KitchenSkill], info: dict[str, Any],
                directory: str | os.PathLike) -> None:
    """``kitchen_<mode>_<kind>.npz`` per trained kind (:meth:`Skill.save`) and ``kitchen_<mode>.json`` (how they were made).

    The layout of the shipped skills: ``--skills-from directory`` loads them back.
    """
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    for kind in trained_kinds(mode):
        skills[kind].save(directory / trained_file(mode, kind))
    (directory / f"kitchen_{mode}.json").write_text(json.dumps(info, indent=2, sort_keys=True) + "\n", encoding="utf-8")


def training_info(mode: str, directory: str | os.PathLike | None = None) -> dict[str, Any]:
    """What :func:`save_skills` recorded about the skills of ``directory`` (default: the shipped ones)."""
    return trained.read_json(trained.source(directory).joinpath(f"kitchen_{mode}.json"))


@dataclass
class KitchenConfig:
    """Settings of the kitchen experiment (defaults: shipped skills, 3 seeds, a few minutes on 2 cores)."""

    mode: Literal["grip", "push"] = "grip"
    """grip: approach/grasp/carry/place; push: approach/push."""
    learner: Literal["smdp_q", "pg"] = "smdp_q"
    """smdp_q: SMDP Q-learning; pg: REINFORCE over options."""
    n_blocks: int = 3
    """Blocks (dishes) on the counter."""
    train: bool = False
    """Tune the skills' gains by CEM (into <run>/checkpoints/) instead of loading them."""
    skills_from: str | None = None
    """Folder of trained skills to load, e.g. <run>/checkpoints of a --train run (default: the shipped ones)."""
    seeds: int = 3
    """Seeds of the high level."""
    seed: int = 0
    """First seed (and the seed of skill training)."""
    episodes: int = 100
    """High-level learning episodes per seed."""
    eval_every: int = 25
    """Episodes between greedy evaluations."""
    eval_episodes: int = 20
    """Greedy episodes per evaluation."""
    gamma: float = 0.99
    """Discount γ."""
    alpha: float = 0.5
    """Step size of the high level."""
    epsilon: float = 0.1
    """Exploration ε of SMDP Q-learning."""
    initial: float = 0.0
    """Initial Q values."""
    max_episode_steps: int | None = None
    """Primitive steps per episode (default per mode: grip 300, push 1000)."""
    es_generations: int = 3
    """CEM generations per trained skill (--train)."""
    es_popsize: int = 8
    """CEM population size (--train)."""
    train_starts: int = 6
    """Start states per CEM evaluation (--train)."""
    heldout_starts: int = 40
    """Held-out start states measuring each skill."""
    gif: bool = True
    """Write a GIF of a cleared counter."""
    gif_size: int = 200
    """Frame size of the GIF (pixels)."""

    def __post_init__(self):  # mode and learner are Literal fields, checked by their declarations first
        if self.max_episode_steps is None:
            self.max_episode_steps = EPISODE_STEPS[self.mode]
        check_ranges(self, positive=("n_blocks", "seeds", "episodes", "eval_every", "eval_episodes",
                                     "max_episode_steps", "es_popsize", "train_starts", "heldout_starts", "gif_size"),
                     non_negative=("es_generations",), probabilities=("epsilon",), discounts=("gamma",))
        if self.train and self.skills_from is not None:
            raise ValueError("--train writes the skills into the run folder; it takes no --skills-from")


def make_learner(cfg: KitchenConfig, n_states: int, n_options: int, seed: int):
    """The high-level learner named by ``cfg.learner`` over ``n_states`` abstract states."""
    if cfg.learner == "smdp_q":
        return QLearning(n_states, n_options, alpha=cfg.alpha, epsilon=cfg.epsilon, initial=cfg.initial, seed=seed)
    return OptionPolicyGradient(n_options, n_states=n_states, alpha=cfg.alpha, seed=seed,
                                baseline=MonteCarlo(Tabular(n_states), alpha=0.1))


def _policy(learner) -> Callable[[Any, np.ndarray], int]:
    """Evaluation choice: Q greedy (random ties), or a sample of the softmax policy (its ties are even)."""
    return learner.greedy if hasattr(learner, "greedy") else learner.act


def evaluate(env: OptionsEnv, learner, n_episodes: int, seed: int) -> dict[str, float]:
    """Greedy episodes (Q-learning: ties broken at random; policy gradient: the policy itself):
    cleared fraction and mean primitive steps."""
    cleared, steps = [], []
    choose = _policy(learner)
    for ep in range(n_episodes):
        stats = run_decisions(env, choose, seed=seed + ep)
        cleared.append(stats["success"])
        steps.append(stats["steps"])
    return {"cleared": float(np.mean(cleared)), "steps": float(np.mean(steps))}


def clear_counter_rate(mode: str, skills: dict[str, KitchenSkill], n_blocks: int, max_episode_steps: int,
                       n_episodes: int, seed: int) -> dict[str, float]:
    """The scripted :func:`clear_counter` option (options calling options) on the evaluation kitchens."""
    world = kitchen_world(mode, n_blocks, max_episode_steps)
    view = KitchenView(world)
    option = clear_counter(view, kitchen_options(world, skills, view))
    rng = np.random.default_rng(seed)
    cleared, steps = [], []
    for ep in range(n_episodes):
        obs, _ = world.reset(seed=seed + ep)
        t = run_option(world, obs, option, 1.0, rng).transition
        cleared.append(bool(t.terminated))
        steps.append(t.k)
    return {"cleared": float(np.mean(cleared)), "steps": float(np.mean(steps))}


def learn_high_level(cfg: KitchenConfig, skills: dict[str, KitchenSkill], seed: int,
                     progress: bool = False) -> dict[str, Any]:
    """The high level (``cfg.learner``) over the options for ``cfg.episodes`` episodes, evaluated every ``eval_every``.

    Returns ``episodes`` (per-episode stats), ``evals`` (``episode``, ``cleared``, ``steps``; episode 0 = before
    learning: random choice among the available options) and ``learn_steps`` (primitive steps while learning).
    """
    env, status = high_level_env(cfg.mode, skills, cfg.n_blocks, cfg.max_episode_steps, cfg.gamma)
    eval_env, _ = high_level_env(cfg.mode, skills, cfg.n_blocks, cfg.max_episode_steps, cfg.gamma)
    learner = make_learner(cfg, status.n_states, len(env.options), seed)
    eval_seed = 10 ** 6 + 1000 * seed
    evals = [{"episode": 0, **evaluate(eval_env, learner, cfg.eval_episodes, eval_seed)}]
    history: list[dict] = []
    bar = tqdm(total=cfg.episodes, disable=not progress, desc=f"high level, seed {seed}", leave=False)
    while len(history) < cfg.episodes:
        n = min(cfg.eval_every, cfg.episodes - len(history))
        for row in learner.learn(env, total_episodes=n).episode_stats[-n:]:
            history.append({**row, "episode": len(history) + 1})
        evals.append({"episode": len(history), **evaluate(eval_env, learner, cfg.eval_episodes, eval_seed)})
        bar.update(n)
        bar.set_postfix(cleared=evals[-1]["cleared"])
    bar.close()
    return {"episodes": history, "evals": evals, "learn_steps": int(sum(r["steps"] for r in history)),
            "learner": learner, "env": env}


# ---------------------------------------------------------------- the run
class _Frames(gym.Wrapper):
    """Keeps every ``every``-th rendered frame of the episodes it steps."""

    def __init__(self, env: gym.Env, every: int = 2):
        super().__init__(env)
        self.frames: list[np.ndarray] = []
        self.every = every
        self._n = 0

    def reset(self, **kwargs):
        out = self.env.reset(**kwargs)
        self.frames, self._n = [self.env.render()], 0
        return out

    def step(self, action):
        out = self.env.step(action)
        self._n += 1
        if self._n % self.every == 0 or out[2] or out[3]:
            self.frames.append(self.env.render())
        return out


def record_cleared(path: Path, mode: str, skills: dict[str, KitchenSkill], learner, n_blocks: int,
                   max_episode_steps: int, seed: int, tries: int = 10, size: int = 160) -> dict[str, Any] | None:
    """GIF of the first greedy episode (from ``seed`` on) that clears the counter; ``None`` if none does."""
    from worlds.render import write_video

    env, _ = high_level_env(mode, skills, n_blocks, max_episode_steps, wrap=_Frames, render_mode="rgb_array",
                            render_size=size)
    choose = _policy(learner)
    for k in range(tries):
        stats = run_decisions(env, choose, seed=seed + k)
        if stats["success"]:
            write_video(env.env.frames, path, fps=15)
            return {"seed": seed + k, "steps": stats["steps"], "path": str(path)}
    return None


def run(cfg: KitchenConfig, out: str | os.PathLike | None = None, progress: bool = True,
        *, tensorboard: bool = True) -> dict[str, Any]:
    """The whole experiment (module docstring) into the run folder ``out``; returns the summary."""
    t0 = time.time()
    folder = RunFolder(out if out is not None else default_run_dir("kitchen"), cfg, tensorboard=tensorboard)
    env = kitchen_world(cfg.mode, cfg.n_blocks, cfg.max_episode_steps)
    counter = StepCount()
    counter.wrap(env)
    if cfg.train:
        skills, log = train_skills(cfg.mode, env, cfg.train_starts, cfg.es_generations, cfg.es_popsize, cfg.seed,
                                   progress)
        skill_steps = counter.steps
        save_skills(cfg.mode, skills, {"skill_steps": skill_steps, "training": log, "command":
                    f"skillworks kitchen --mode {cfg.mode} --train --es-generations {cfg.es_generations} "
                    f"--es-popsize {cfg.es_popsize} --train-starts {cfg.train_starts} --seed {cfg.seed}"},
                    folder.checkpoint_dir)
    else:
        skills = load_skills(cfg.mode, env, cfg.skills_from)
        skill_steps = int(training_info(cfg.mode, cfg.skills_from).get("skill_steps", 0))
    heldout = range(5 * 10 ** 6, 5 * 10 ** 6 + cfg.heldout_starts)
    skill_rows = []
    rng = np.random.default_rng(cfg.seed)
    for kind in SKILL_SETS[cfg.mode]:
        r = evaluate_skill(cfg.mode, kind, skills[kind], env, heldout, skills, rng)
        skill_rows.append({"skill": kind, **r, **{f"param_{k}": v for k, v in skills[kind].params().items()}})
        if progress:
            print(f"skill {kind:9s} success {r['success']:.3f} from {r['starts']} held-out starts, "
                  f"{r['steps']:.1f} steps")
    with open(folder.path / "skills.csv", "w", newline="", encoding="utf-8") as f:
        keys = sorted({k for r in skill_rows for k in r}, key=lambda k: (k != "skill", k))
        w = csv.DictWriter(f, fieldnames=keys)
        w.writeheader()
        w.writerows(skill_rows)

    evals_log = CsvLog(folder.path / "eval.csv")
    done = folder.done_keys("seed")
    results = []
    for s in range(cfg.seed, cfg.seed + cfg.seeds):
        res = learn_high_level(cfg, skills, s, progress)
        if (s,) not in done:
            folder.log_many([{"seed": s, "episode": r["episode"], "steps": r["steps"], "decisions": r["decisions"],
                              "return": r["return"], "success": r["success"]} for r in res["episodes"]])
            evals_log.extend([{"seed": s, **e} for e in res["evals"]])
        results.append(res)
        if progress:
            e = res["evals"][-1]
            print(f"seed {s}: cleared {e['cleared']:.2f} of {cfg.eval_episodes} greedy episodes after "
                  f"{e['episode']} high-level episodes ({e['steps']:.0f} steps each; before learning: "
                  f"{res['evals'][0]['cleared']:.2f}, {res['evals'][0]['steps']:.0f} steps)")
    scripted = clear_counter_rate(cfg.mode, skills, cfg.n_blocks, cfg.max_episode_steps, cfg.eval_episodes,
                                  10 ** 6 + 1000 * cfg.seed)
    if progress:
        print(f"the scripted clear-the-counter option: cleared {scripted['cleared']:.2f}, "
              f"{scripted['steps']:.0f} steps each")
    x = np.array([e["episode"] for e in results[0]["evals"]])
    cleared = np.array([[e["cleared"] for e in r["evals"]] for r in results])
    steps = np.array([[e["steps"] for e in r["evals"]] for r in results])
    label = {"smdp_q": "SMDP Q-learning", "pg": "policy gradient"}[cfg.learner] + " over kitchen options"
    evals = f"{cfg.eval_episodes} greedy evaluation episodes per point"
    plot_curves({label: cleared}, folder.plot_path("learning"), x=x, smooth=None, fraction=True,
                xlabel="high-level training episodes", ylabel="fraction of blocks cleared (greedy)",
                title=f"Kitchen ({cfg.mode}): blocks cleared while learning\n({evals})")
    plot_curves({label: steps}, folder.plot_path("steps"), x=x, smooth=None,
                xlabel="high-level training episodes", ylabel="primitive steps per evaluation episode",
                title=f"Kitchen ({cfg.mode}): episode length while learning\n({evals})")
    gif = None
    if cfg.gif:
        gif = record_cleared(folder.path / "cleared.gif", cfg.mode, skills, results[0]["learner"], cfg.n_blocks,
                             cfg.max_episode_steps, 10 ** 7, size=cfg.gif_size)
    learn_steps = [r["learn_steps"] for r in results]
    summary = {"mode": cfg.mode, "n_blocks": cfg.n_blocks, "episodes": cfg.episodes,
               "cleared_final": cleared[:, -1].tolist(), "cleared_median": float(np.median(cleared[:, -1])),
               "cleared_before_learning": cleared[:, 0].tolist(), "steps_final": steps[:, -1].tolist(),
               "skill_steps": skill_steps, "learn_steps": learn_steps,
               "budget_steps": [skill_steps + n for n in learn_steps],
               "clear_counter": scripted, "skills": skill_rows, "gif": gif, "seconds": time.time() - t0,
               "run_dir": str(folder.path)}
    (folder.path / "summary.json").write_text(json.dumps(summary, indent=2) + "\n", encoding="utf-8")
    lines = [f"# Kitchen ({cfg.n_blocks} blocks, mode {cfg.mode})", "",
             "| skill | success (held-out starts) | mean steps |", "|---|---|---|"]
    lines += [f"| {r['skill']} | {r['success']:.3f} ({r['starts']}) | {r['steps']:.1f} |" for r in skill_rows]
    lines += ["", f"High level: {label.split(' over')[0]} over {len(results[0]['env'].options)} options on the block-status "
              f"abstraction, {cfg.episodes} episodes, {cfg.seeds} seeds.", "",
              f"* cleared by the greedy policy after learning (median over seeds): {summary['cleared_median']:.2f}"
              f" (per seed {cleared[:, -1].tolist()}); before learning {cleared[:, 0].tolist()}",
              f"* primitive steps per evaluation episode: {steps[:, 0].mean():.0f} before, "
              f"{steps[:, -1].mean():.0f} after learning",
              f"* the scripted clear-the-counter option (options calling options) on the same kitchens: cleared "
              f"{scripted['cleared']:.2f}, {scripted['steps']:.0f} steps",
              f"* primitive steps spent: skills {skill_steps}, high level {learn_steps}",
              f"* wall time {summary['seconds']:.0f} s"]
    (folder.path / "summary.md").write_text("\n".join(lines) + "\n", encoding="utf-8")
    folder.close()
    return summary


@dataclass
class KitchenCommand(Command[KitchenConfig]):
    """``skillworks kitchen``: the config's flags, ``--out``, ``--quiet``."""


def main(argv: list[str] | None = None) -> int:
    """``skillworks kitchen ...``."""
    return experiment_main("kitchen", KitchenCommand, run, argv, doc_summary(__doc__))


if __name__ == "__main__":
    sys.exit(main())
