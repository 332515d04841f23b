"""The kitchen-cleaning robot: ES-trained skills as options, a high level that learns which to run.

Run ``skillworks kitchen`` (or ``python examples/kitchen.py``).

1. **Skills** (:mod:`skills.kitchen`), one per block and kind, parameterised by
   the option's block and its target:

   * with the gripper (default, ``--mode grip``): *approach* the block until
     touching it, *grasp* it, *carry* it along its route to the target, *place*
     it (release);
   * without (``--mode push``): *approach* the push pose behind the block
     relative to its route to the target, then *push* it along that route.

   The gains of each kind are tuned by CEM (``--train``) on the skill's own
   subgoal from sampled start states, or the shipped ones in
   ``skills/trained/kitchen_<mode>_<skill>.npz`` are loaded.  Every skill's
   success rate is measured from held-out starts.

2. **Options** (:func:`kitchen_options`): ``Option.from_skill`` with initiation
   = "block ``i`` is not in its target and the agent can reach it" (approach:
   hands free; grasp: touching it; carry: holding it; place: holding it inside its
   target; push: at its push pose) and termination = the subgoal (touching /
   holding / block in target / released), or contact lost, or the time limit.
   :func:`clear_counter` is an option whose policy returns these options
   (options calling options): approach → grasp → carry → place, block by block.

3. **High level**: SMDP Q-learning (``--learner smdp_q``) or REINFORCE over
   options with a Monte-Carlo baseline (``--learner pg``) on :class:`BlockStatus`
   (which blocks are in their targets × where the agent is: nearest undone block,
   block graspable, block held) over the per-block options, through
   :class:`options.env.OptionsEnv` with initiation masks; the greedy policy is
   evaluated on fresh kitchens every ``eval_every`` episodes.

The run folder gets ``config.json``, ``metrics.csv`` (one row per learning
episode and seed), ``skills.csv``, ``eval.csv``, ``learning.png``,
``cleared.gif`` and ``summary.md``.
"""

from __future__ import annotations

import argparse
import csv
import json
import time
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any, Callable

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from tqdm.auto import tqdm

from options.env import OptionsEnv, run_high_level
from options.execution import run_option
from options.gradient import OptionPolicyGradient
from options.learners import QLearning
from options.option import Option
from options.regions import predicate
from options.values import MonteCarlo, Tabular
from skills.kitchen import Approach, Carry, Grasp, KitchenSkill, Place, Push, PushApproach, load_skill, obs_layout
from skills.optimizers import CEM, maximize
from worlds import physics
from worlds.kitchen import KitchenEnv

MODES = ("grip", "push")
LEARNERS = ("smdp_q", "pg")
"""High-level learners: SMDP Q-learning (ε-greedy) and REINFORCE over options with a Monte-Carlo baseline."""
SKILLS = {"grip": {"approach": Approach, "grasp": Grasp, "carry": Carry, "place": Place},
          "push": {"approach": PushApproach, "push": Push}}
TRAINED = {"grip": ("approach", "carry"), "push": ("approach", "push")}
"""The skills with gains (the others are fixed actions)."""
EPISODE_STEPS = {"grip": 300, "push": 1000}
"""Default episode length per mode: pushing dishes round the counter takes longer than carrying them."""
TIME_LIMITS = {"approach": 60, "grasp": 1, "carry": 120, "place": 1, "push": 150}
TRAINED_DIR = Path(__file__).resolve().parent.parent / "skills" / "trained"
TOUCH = 0.04
"""Touching = the agent's centre within ``radius + TOUCH`` of the block (the world grasps within 0.05)."""


# ---------------------------------------------------------------- what the observation says
class KitchenView:
    """Predicates over a kitchen observation: block in target, touching, holding, at the push pose.

    Built from a :class:`~worlds.kitchen.KitchenEnv` (its layout, target cells,
    block sizes and assignment are static); every method reads only ``obs``.
    """

    def __init__(self, env: KitchenEnv):
        env = env.unwrapped
        self.n_blocks = env.n_blocks
        self.gripper = env.gripper
        self.radius = env.radius
        self.layout = env.layout
        self.half = np.asarray(env.block_sizes) / 2
        self._b0, self._t0 = obs_layout(self.n_blocks, self.gripper)
        masks = env._target_masks
        self._masks = np.stack([masks[k] for k in env._block_target])  # (n, H, W): block i's target cells

    def blocks(self, obs) -> np.ndarray:
        """``(n, 4)``: x, y, cos θ, sin θ per block."""
        return np.asarray(obs[self._b0:self._t0], dtype=float).reshape(self.n_blocks, 4)

    def done(self, obs) -> np.ndarray:
        """``bool[n]``: every corner of block ``i`` lies in its target's cells."""
        b = self.blocks(obs)
        corners = physics.box_corners(b[:, 0], b[:, 1], b[:, 2], b[:, 3], self.half, self.half)
        cells = physics.cells_of(self.layout, corners)
        H, W = self.layout.height, self.layout.width
        rows, cols = np.clip(cells[..., 0], 0, H - 1), np.clip(cells[..., 1], 0, W - 1)
        return self._masks[np.arange(self.n_blocks)[:, None], rows, cols].all(axis=1)

    def distances(self, obs) -> np.ndarray:
        """``float[n]``: distance from the agent's centre to each block's square."""
        b = self.blocks(obs)
        d = np.asarray(obs[0:2], dtype=float) - b[:, :2]
        qx = np.abs(b[:, 2] * d[:, 0] + b[:, 3] * d[:, 1]) - self.half
        qy = np.abs(-b[:, 3] * d[:, 0] + b[:, 2] * d[:, 1]) - self.half
        return np.hypot(np.maximum(qx, 0.0), np.maximum(qy, 0.0))

    def touching(self, obs) -> np.ndarray:
        return self.distances(obs) <= self.radius + TOUCH

    def graspable(self, obs) -> int | None:
        """The block a grasp would take: the nearest one, if touching (``None`` while holding)."""
        if self.held(obs) is not None:
            return None
        d = self.distances(obs)
        i = int(np.argmin(d))
        return i if d[i] <= self.radius + TOUCH else None

    def held(self, obs) -> int | None:
        """The held block (the observation of :class:`HeldBlock`: ``obs[4] = i + 1``), else ``None``."""
        if not self.gripper or obs[4] < 0.5:
            return None
        return int(round(float(obs[4]))) - 1


class BlockStatus:
    """Abstraction ``s = phase·2ⁿ + Σ_i 2^i·done_i`` for the high level.

    ``done_i``: block ``i`` in its target.  ``phase`` says where the agent is:
    ``j`` (``0 ≤ j < n``) hands free, no undone block graspable, ``j`` the nearest
    undone block (0 when all are done); ``n + i`` undone block ``i`` graspable;
    ``2n + i`` holding block ``i`` (gripper) — without the gripper, ``n + i`` at
    block ``i``'s push pose.
    """

    def __init__(self, view: KitchenView, at_pose: Callable[[Any], np.ndarray] | None = None):
        self.view = view
        self.at_pose = at_pose
        n = view.n_blocks
        self.n_phases = (3 if view.gripper else 2) * n
        self.n_states = self.n_phases * 2 ** n
        self.observation_space = spaces.Discrete(self.n_states)
        self._bits = 2 ** np.arange(n)

    def __call__(self, obs) -> int:
        v, n = self.view, self.view.n_blocks
        done = v.done(obs)
        code = int(done @ self._bits)
        if v.gripper:
            h = v.held(obs)
            if h is not None:
                return (2 * n + h) * 2 ** n + code
            g = v.graspable(obs)
            if g is not None and not done[g]:
                return (n + g) * 2 ** n + code
        elif self.at_pose is not None:
            near = np.flatnonzero(self.at_pose(obs) & ~done)
            if near.size:
                return (n + int(near[0])) * 2 ** n + code
        undone = np.flatnonzero(~done)
        j = int(undone[np.argmin(v.distances(obs)[undone])]) if undone.size else 0
        return j * 2 ** n + code


# ---------------------------------------------------------------- skills
def make_skill(mode: str, kind: str, env: KitchenEnv, block: int = 0, params=None) -> KitchenSkill:
    """A fresh skill of ``kind`` for ``block`` in ``env`` (default gains unless ``params``)."""
    if mode not in MODES:
        raise ValueError(f"unknown mode {mode!r}; choose from {list(MODES)}")
    if kind not in SKILLS[mode]:
        raise ValueError(f"mode {mode!r} has no skill {kind!r} (skills: {list(SKILLS[mode])})")
    e = env.unwrapped
    return SKILLS[mode][kind](block, e.n_blocks, e.gripper, str(e.layout), params=params, max_speed=e.max_speed,
                              radius=e.radius, block_size=float(e.block_sizes[0]))


def trained_path(mode: str, kind: str, directory: Path = TRAINED_DIR) -> Path:
    return Path(directory) / f"kitchen_{mode}_{kind}.npz"


def load_skills(mode: str, env: KitchenEnv, directory: Path = TRAINED_DIR) -> dict[str, KitchenSkill]:
    """Skills of ``mode`` for block 0 (shipped gains where trained; :meth:`KitchenSkill.for_block` for others)."""
    out = {}
    for kind in SKILLS[mode]:
        if kind in TRAINED[mode]:
            saved = load_skill(trained_path(mode, kind, directory))
            out[kind] = make_skill(mode, kind, env, 0, saved.get_params())
        else:
            out[kind] = make_skill(mode, kind, env)
    return out


# ---------------------------------------------------------------- options
def push_pose_check(view: KitchenView, skills: dict[str, KitchenSkill], tol: float = 0.2) -> Callable[[Any], np.ndarray]:
    """``obs -> bool[n]``: the agent within ``tol`` of block ``i``'s push pose."""
    approach = skills["approach"]
    gap = approach.params()["gap"]
    per_block = [approach.for_block(i) for i in range(view.n_blocks)]

    def at_pose(obs) -> np.ndarray:
        p = np.asarray(obs[0:2], dtype=float)
        return np.array([np.linalg.norm(s.pose(obs, gap)[0] - p) <= tol for s in per_block])

    return at_pose


def kitchen_options(env: KitchenEnv, skills: dict[str, KitchenSkill], view: KitchenView | None = None,
                    time_limits: dict[str, int] | None = None) -> list[Option]:
    """Per-block options of the skills (module docstring), ordered block by block in ``skills`` order."""
    view = view or KitchenView(env)
    limits = TIME_LIMITS | (time_limits or {})
    opts: list[Option] = []
    at_pose = None if view.gripper else push_pose_check(view, skills)
    for i in range(view.n_blocks):
        undone = predicate(f"block {i} not in its target", lambda o, i=i: not view.done(o)[i])
        done = predicate(f"block {i} in its target", lambda o, i=i: bool(view.done(o)[i]))
        if view.gripper:
            free = predicate("hands free", lambda o: view.held(o) is None)
            touch = predicate(f"block {i} graspable", lambda o, i=i: view.graspable(o) == i)
            holding = predicate(f"holding block {i}", lambda o, i=i: view.held(o) == i)
            regions = {
                "approach": (undone & free & ~touch, touch),
                "grasp": (undone & free & touch, None),
                "carry": (undone & holding, done | ~holding),
                "place": (done & holding, None),
            }
        else:
            pose = predicate(f"at block {i}'s push pose", lambda o, i=i: bool(at_pose(o)[i]))
            near = predicate(f"pushing block {i}",
                             lambda o, i=i: bool(view.distances(o)[i] <= view.radius + 0.25))
            regions = {"approach": (undone & ~pose, pose), "push": (undone & pose, done | ~near)}
        for kind, (init, term) in regions.items():
            skill = skills[kind].for_block(i)
            opts.append(Option.from_skill(skill, initiation=init, termination=term, time_limit=limits[kind],
                                          name=f"{kind} block {i}"))
    return opts


class _ClearPolicy:
    """Picks the next per-block option: finish the held block, else grasp a touched one, else approach the nearest."""

    def __init__(self, view: KitchenView, options: list[Option]):
        self.view = view
        self.by_name = {o.name: o for o in options}

    def act(self, obs) -> Option:
        v = self.view
        done = v.done(obs)
        if v.gripper:
            h = v.held(obs)
            if h is not None:
                return self.by_name[f"{'place' if done[h] else 'carry'} block {h}"]
            g = v.graspable(obs)
            if g is not None and not done[g]:
                return self.by_name[f"grasp block {g}"]
        undone = np.flatnonzero(~done)
        i = int(undone[np.argmin(v.distances(obs)[undone])])
        for kind in ("push", "approach"):
            o = self.by_name.get(f"{kind} block {i}")
            if o is not None and o.initiation(obs):
                return o
        raise RuntimeError(f"clear the counter: no option of block {i} can start here")


def clear_counter(view: KitchenView, options: list[Option], time_limit: int = 1000) -> Option:
    """An option over options: puts every block in its target and lets go (initiation: not yet so)."""
    cleared = predicate("every block in its target, hands free",
                        lambda o: bool(view.done(o).all()) and view.held(o) is None)
    return Option("clear the counter", _ClearPolicy(view, options), initiation=~cleared, termination=cleared,
                  time_limit=time_limit)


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


class HeldBlock(gym.ObservationWrapper):
    """The kitchen's held flag ``obs[4]`` replaced by ``i + 1`` while block ``i`` is held (0 when none).

    The world's flag says *that* a block is held, not which; touching two blocks
    makes "the nearest one" ambiguous.  Bounds of that entry become ``[0, n_blocks]``.
    """

    def __init__(self, env: KitchenEnv):
        if not env.unwrapped.gripper:
            raise ValueError("HeldBlock needs a kitchen with gripper=True")
        super().__init__(env)
        low, high = env.observation_space.low.copy(), env.observation_space.high.copy()
        high[4] = env.unwrapped.n_blocks
        self.observation_space = spaces.Box(low, high, dtype=np.float32)

    def observation(self, obs):
        held = self.env.unwrapped.held
        obs = obs.copy()
        obs[4] = 0.0 if held is None else held + 1.0
        return obs


def make_env(mode: str = "grip", n_blocks: int = 3, max_episode_steps: int = 500, **kwargs) -> gym.Env:
    """The kitchen of the experiment: sparse reward; in ``grip`` mode with the gripper, wrapped in :class:`HeldBlock`."""
    if mode not in MODES:
        raise ValueError(f"unknown mode {mode!r}; choose from {list(MODES)}")
    env = KitchenEnv(n_blocks=n_blocks, gripper=mode == "grip", max_episode_steps=max_episode_steps, **kwargs)
    return HeldBlock(env) if mode == "grip" else env


# ---------------------------------------------------------------- skill training and evaluation
def _reset_for(env: KitchenEnv, seed: int) -> tuple[np.ndarray, int]:
    """A start for a skill episode: random agent cell and blocks (from ``seed``), and the block to work on."""
    e = env.unwrapped
    rng = np.random.default_rng(seed)
    start = e._spawn_cells[int(rng.integers(len(e._spawn_cells)))]
    obs, _ = env.reset(seed=int(seed), options={"start": start})
    return obs, int(rng.integers(e.n_blocks))


def skill_episode(mode: str, kind: str, skill: KitchenSkill, env: KitchenEnv, seed: int,
                  skills: dict[str, KitchenSkill], rng: np.random.Generator) -> tuple[bool, int] | None:
    """Run ``skill``'s option from a start of ``seed`` (its earlier skills in ``skills`` lead there).

    Returns ``(reached its subgoal, steps)``; ``None`` when the lead-in failed (no valid start).
    """
    view = KitchenView(env)
    obs, block = _reset_for(env, seed)
    chain = list(SKILLS[mode])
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
    skills = {k: make_skill(mode, k, env) for k in SKILLS[mode]}
    log = {}
    for i, kind in enumerate(TRAINED[mode]):
        skills[kind], result = train_skill(mode, kind, env, skills, starts, generations, popsize, seed + i, progress)
        log[kind] = {"score": float(result.value), "evals": int(result.n_evals), "params": skills[kind].params()}
    return skills, log


def save_skills(mode: str, skills: dict[str, KitchenSkill], info: dict[str, Any], directory: Path = TRAINED_DIR) -> None:
    """``kitchen_<mode>_<kind>.npz`` per trained kind (:meth:`Skill.save`) and ``kitchen_<mode>.json`` (how they were made)."""
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    for kind in TRAINED[mode]:
        skills[kind].save(trained_path(mode, kind, directory))
    (directory / f"kitchen_{mode}.json").write_text(json.dumps(info, indent=2, sort_keys=True) + "\n", encoding="utf-8")


def training_info(mode: str, directory: Path = TRAINED_DIR) -> dict[str, Any]:
    """What :func:`save_skills` recorded about the shipped skills (primitive steps spent, command)."""
    path = Path(directory) / f"kitchen_{mode}.json"
    return json.loads(path.read_text(encoding="utf-8")) if path.exists() else {}


# ---------------------------------------------------------------- the high level
@dataclass
class KitchenConfig:
    """Settings of the kitchen experiment (defaults: shipped skills, 3 seeds, a few minutes on 2 cores)."""

    mode: str = "grip"
    learner: str = "smdp_q"
    n_blocks: int = 3
    train: bool = False
    seeds: int = 3
    seed: int = 0
    episodes: int = 100
    eval_every: int = 25
    eval_episodes: int = 20
    gamma: float = 0.99
    alpha: float = 0.5
    epsilon: float = 0.1
    initial: float = 0.0
    max_episode_steps: int | None = None
    """Primitive steps per episode; ``None``: :data:`EPISODE_STEPS` of the mode."""
    es_generations: int = 3
    es_popsize: int = 8
    train_starts: int = 6
    heldout_starts: int = 40
    gif: bool = True
    gif_size: int = 200

    def __post_init__(self):
        if self.mode not in MODES:
            raise ValueError(f"unknown mode {self.mode!r}; choose from {list(MODES)}")
        if self.max_episode_steps is None:
            self.max_episode_steps = EPISODE_STEPS[self.mode]
        if self.learner not in LEARNERS:
            raise ValueError(f"unknown learner {self.learner!r}; choose from {list(LEARNERS)}")
        for name in ("n_blocks", "seeds", "episodes", "eval_every", "eval_episodes", "max_episode_steps",
                     "es_popsize", "train_starts", "heldout_starts", "gif_size"):
            if getattr(self, name) < 1:
                raise ValueError(f"{name} must be positive, got {getattr(self, name)}")
        if self.es_generations < 0:
            raise ValueError(f"es_generations must be ≥ 0, got {self.es_generations}")


def high_level_env(mode: str, skills: dict[str, KitchenSkill], n_blocks: int = 3, max_episode_steps: int = 500,
                   gamma: float = 0.99, wrap: Callable[[gym.Env], gym.Env] | None = None,
                   **env_kwargs) -> tuple[OptionsEnv, BlockStatus]:
    """The SMDP over the per-block options, observed through :class:`BlockStatus` (``wrap`` wraps the world)."""
    world = make_env(mode, n_blocks, max_episode_steps, **env_kwargs)
    if wrap is not None:
        world = wrap(world)
    view = KitchenView(world)
    opts = kitchen_options(world, skills, view)
    status = BlockStatus(view, None if view.gripper else push_pose_check(view, skills))
    return OptionsEnv(world, opts, gamma=gamma, observation=status), status


def make_learner(cfg: KitchenConfig, n_states: int, n_options: int, seed: int):
    """The high-level learner named by ``cfg.learner`` over ``n_states`` abstract states."""
    if cfg.learner == "smdp_q":
        return QLearning(n_states, n_options, alpha=cfg.alpha, epsilon=cfg.epsilon, initial=cfg.initial, seed=seed)
    return OptionPolicyGradient(n_options, n_states=n_states, alpha=cfg.alpha, seed=seed,
                                baseline=MonteCarlo(Tabular(n_states), alpha=0.1))


def _policy(learner) -> Callable[[Any, np.ndarray], int]:
    """Evaluation choice: Q greedy (random ties), or a sample of the softmax policy (its ties are even)."""
    return learner.greedy if hasattr(learner, "greedy") else learner.act


def _episode(env: OptionsEnv, choose: Callable[[Any, np.ndarray], int], seed: int) -> tuple[bool, dict]:
    """One episode choosing by ``choose(obs, mask)``: whether it cleared, and the last ``info``."""
    obs, info = env.reset(seed=seed)
    while True:
        obs, _, terminated, truncated, info = env.step(choose(obs, info["action_mask"]))
        if terminated or truncated:
            return bool(terminated), info


def evaluate(env: OptionsEnv, learner, n_episodes: int, seed: int) -> dict[str, float]:
    """Greedy episodes (Q-learning: ties broken at random; policy gradient: the policy itself):
    cleared fraction and mean primitive steps."""
    cleared, steps = [], []
    choose = _policy(learner)
    for ep in range(n_episodes):
        terminated, info = _episode(env, choose, seed + ep)
        cleared.append(terminated)
        steps.append(info["steps"])
    return {"cleared": float(np.mean(cleared)), "steps": float(np.mean(steps))}


def clear_counter_rate(mode: str, skills: dict[str, KitchenSkill], n_blocks: int, max_episode_steps: int,
                       n_episodes: int, seed: int) -> dict[str, float]:
    """The scripted :func:`clear_counter` option (options calling options) on the evaluation kitchens."""
    world = make_env(mode, n_blocks, max_episode_steps)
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
    env.reset(seed=seed)
    while len(history) < cfg.episodes:
        n = min(cfg.eval_every, cfg.episodes - len(history))
        chunk = run_high_level(env, learner, n)
        for row in chunk:
            row["episode"] = len(history) + 1
            history.append(row)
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
        terminated, info = _episode(env, choose, seed + k)
        if terminated:
            write_video(env.env.frames, path, fps=15)
            return {"seed": seed + k, "steps": info["steps"], "path": str(path)}
    return None


def run(cfg: KitchenConfig, out: str | Path, progress: bool = True, trained_dir: Path = TRAINED_DIR) -> dict[str, Any]:
    """The whole experiment (module docstring) into the run folder ``out``; returns the summary."""
    from examples.plots import plot_curves
    from examples.runs import CsvLog, RunFolder

    t0 = time.time()
    folder = RunFolder(out, cfg, tensorboard=False)
    env = make_env(cfg.mode, cfg.n_blocks, cfg.max_episode_steps)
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
        skills = load_skills(cfg.mode, env, trained_dir)
        skill_steps = int(training_info(cfg.mode, trained_dir).get("skill_steps", 0))
    heldout = range(5 * 10 ** 6, 5 * 10 ** 6 + cfg.heldout_starts)
    skill_rows = []
    rng = np.random.default_rng(cfg.seed)
    for kind in SKILLS[cfg.mode]:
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
    plot_curves({label: cleared}, folder.plot_path("learning"), x=x,
                xlabel="high-level episodes", ylabel="fraction cleared (greedy)", title="kitchen: learning")
    plot_curves({label: steps}, folder.plot_path("steps"), x=x,
                xlabel="high-level episodes", ylabel="primitive steps per evaluation episode")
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
               "clear_counter": scripted, "skills": skill_rows, "gif": gif, "seconds": time.time() - t0, "folder": str(folder.path)}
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


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="skillworks kitchen", description=__doc__.split("\n\n")[0],
                                formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    defaults = KitchenConfig()
    for f in fields(KitchenConfig):
        flag = "--" + f.name.replace("_", "-")
        value = getattr(defaults, f.name)
        if isinstance(value, bool):
            p.add_argument(flag, action=argparse.BooleanOptionalAction, default=value)
        elif f.name == "mode":
            p.add_argument(flag, choices=MODES, default=value, help="grip: approach/grasp/carry/place; push: approach/push")
        elif f.name == "max_episode_steps":
            p.add_argument(flag, type=int, default=None, help=f"default per mode: {EPISODE_STEPS}")
        elif f.name == "learner":
            p.add_argument(flag, choices=LEARNERS, default=value, help="smdp_q: SMDP Q-learning; pg: REINFORCE over options")
        else:
            p.add_argument(flag, type=type(value), default=value)
    p.add_argument("--out", default="runs/kitchen", help="run folder")
    p.add_argument("--ship", action="store_true", help="with --train: also write the skills to skills/trained/")
    return p


def main(argv: list[str] | None = None) -> dict[str, Any]:
    args = _parser().parse_args(argv)
    cfg = KitchenConfig(**{f.name: getattr(args, f.name) for f in fields(KitchenConfig)})
    summary = run(cfg, args.out)
    if args.ship and cfg.train:
        src = Path(summary["folder"]) / "checkpoints"
        for kind in TRAINED[cfg.mode]:
            trained_path(cfg.mode, kind).write_bytes(trained_path(cfg.mode, kind, src).read_bytes())
        (TRAINED_DIR / f"kitchen_{cfg.mode}.json").write_bytes((src / f"kitchen_{cfg.mode}.json").read_bytes())
        print(f"shipped the skills to {TRAINED_DIR}")
    print(f"run folder: {summary['folder']}")
    return summary


if __name__ == "__main__":
    main()
