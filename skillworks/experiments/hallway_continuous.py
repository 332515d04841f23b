"""The hallway experiment on physics: continuous hallway skills as options in the pymunk four rooms.

Run ``skillworks hallway --world continuous`` (or ``python examples/hallway_continuous.py``).

1. **Skills.**  One skill per (room, hallway of that room) — the eight hallway
   options of Sutton, Precup & Singh (1999) — of one of two kinds:

   * ``dmp``: a 2-D :class:`~skills.dmp.DMP` imitated from planner paths (shortest
     cell paths through the room on the layout graph → cell-centre waypoints →
     corner-cut, constant-speed demonstrations), then refined by CEM on reaching
     its hallway from start states sampled afresh each generation in the room (the
     refinement is kept only if it scores better on validation starts); it tracks its desired
     trajectory with ``a·v_max = k_p·(y_d − p) + ẏ_d``;
   * ``stable_linear``: the structured policy ``v = diag(e^θ)·(t − s)`` of
     :class:`~skills.policies.StableLinearPolicy` (gains and target searched) trained by CEM.

   Training rolls out a whole population at once: many disks in one pymunk space
   that do not collide with each other, built from the same :mod:`worlds.physics`
   pieces as :class:`~worlds.four_rooms.FourRoomsEnv`.  Every skill's success rate
   (reaching its hallway before leaving the room or its time limit) is measured
   from held-out start states.  ``--train`` retrains; otherwise the shipped skills
   in ``skills/trained/four_rooms/`` are loaded.

2. **Options.**  ``Option.from_skill(skill, initiation, termination, time_limit)``
   with :func:`options.regions.hallway_regions`: initiation = the room or its other
   hallway; termination = the target hallway reached, or the room left; time limit 60 steps.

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

import argparse
import json
import time
from collections import deque
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pymunk
from tqdm.auto import tqdm

from examples.runs import run_from_args
from options.abstraction import RBFFeatures, RoomAbstraction
from options.env import OptionsEnv, run_high_level
from options.gradient import OptionPolicyGradient
from options.learners import LinearQLearning, QLearning
from options.option import Option
from options.regions import at_hallway, hallway_regions, in_cells, in_room
from options.values import MonteCarlo, Tabular
from skills.dmp import DMP
from skills.hallway import VelocityCommand, clip_disk_batch
from skills.optimizers import CEM, maximize
from skills.policies import StableLinearPolicy
from worlds import physics
from worlds.four_rooms import FourRoomsEnv
from worlds.layout import Cell, Layout
from worlds.layouts import FOUR_ROOMS, G1, G2, START

SKILL_KINDS = ("dmp", "stable_linear")
GOALS = {"G1": G1, "G2": G2}
STARTS = {"random": None, "corner": START}
"""Episode starts: a uniformly random free cell (jittered), or the paper's upper-left corner."""
LEARNERS = ("smdp_q", "linear_q", "pg")
TRAINED_DIR = Path(__file__).resolve().parent.parent / "skills" / "trained" / "four_rooms"
DT, SUBSTEPS, MAX_SPEED, RADIUS = 0.1, 10, 2.0, 0.25
DMP_BASIS, DMP_DURATION, DMP_KP = 8, 4.0, 3.0


@dataclass
class ContinuousConfig:
    """Settings of the continuous hallway experiment (defaults: shipped skills, 3 seeds, ~1 min on 2 cores)."""

    skills: str = "dmp"
    train: bool = False
    goal: str = "G1"
    start: str = "random"
    seeds: int = 3
    seed: int = 0
    episodes: int = 100
    eval_episodes: int = 50
    learners: tuple[str, ...] = LEARNERS
    gamma: float = 0.99
    alpha: float = 0.25
    epsilon: float = 0.1
    time_limit: int = 60
    max_episode_steps: int = 500
    es_generations: int = 4
    es_popsize: int = 8
    train_starts: int = 10
    heldout_starts: int = 200
    gif: bool = True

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
        for name in ("seeds", "episodes", "eval_episodes", "time_limit", "es_popsize", "train_starts",
                     "heldout_starts", "max_episode_steps"):
            if getattr(self, name) < 1:
                raise ValueError(f"{name} must be positive, got {getattr(self, name)}")
        if self.es_generations < 0:
            raise ValueError(f"es_generations must be ≥ 0, got {self.es_generations}")


# ---------------------------------------------------------------- batched physics for skill search
class DiskBatch:
    """``N`` disks in one pymunk space that collide with the walls but not with each other.

    Each disk is a :class:`worlds.physics.Agent` with the four rooms' drive, speed
    cap, step ``dt`` and substeps, so a batch step is ``N`` env steps of
    :class:`~worlds.four_rooms.FourRoomsEnv` at once.
    """

    def __init__(self, layout: Layout, positions: np.ndarray, velocities: np.ndarray):
        self.space = physics.make_space()
        physics.add_walls(self.space, physics.wall_rects(layout))
        self.agents = []
        no_self_collision = pymunk.ShapeFilter(group=1)
        for p, v in zip(positions, velocities):
            a = physics.Agent(self.space, tuple(p), RADIUS, 1.0, MAX_SPEED, DT / SUBSTEPS, drive="velocity")
            a.shape.filter = no_self_collision
            a.body.velocity = tuple(v)
            a.command_velocity(*v)
            self.agents.append(a)

    def state(self) -> tuple[np.ndarray, np.ndarray]:
        p = np.array([a.body.position for a in self.agents])
        v = np.array([a.body.velocity for a in self.agents])
        return p, v

    def step(self, actions: np.ndarray) -> None:
        """Command normalised velocities ``actions (N, 2)`` (onto the unit disk) for one env step."""
        u = clip_disk_batch(actions) * MAX_SPEED
        for a, (vx, vy) in zip(self.agents, u.tolist()):
            a.command_velocity(vx, vy)
        for _ in range(SUBSTEPS):
            self.space.step(DT / SUBSTEPS)


def rollout_batch(layout: Layout, policy, positions: np.ndarray, velocities: np.ndarray,
                  target: Any, away: Any, horizon: int) -> tuple[np.ndarray, np.ndarray, int]:
    """Run ``policy(k, P, V) -> actions`` from each start until ``target`` (success), ``away`` or ``horizon``.

    Returns ``success[N]``, ``steps[N]`` (steps taken) and the primitive steps simulated
    (stopped disks are held at rest and not counted).
    """
    batch = DiskBatch(layout, positions, velocities)
    n = len(positions)
    active = np.ones(n, bool)
    success = np.zeros(n, bool)
    steps = np.zeros(n, np.int64)
    for k in range(horizon):
        p, v = batch.state()
        a = np.where(active[:, None], policy(k, p, v), 0.0)
        batch.step(a)
        steps += active
        p, _ = batch.state()
        hit = active & target.contains_batch(p)
        gone = active & away.contains_batch(p)
        success |= hit
        active &= ~(hit | gone)
        if not active.any():
            break
    return success, steps, int(steps.sum())


# ---------------------------------------------------------------- start states, demonstrations
def sample_starts(layout: Layout, room: int, doors: list[Cell], target: Cell, n: int,
                  rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """Start states of an option: 80% uniform in the room (speed ≤ 1), 20% at another hallway moving in."""
    cells = sorted(layout.rooms[room], key=layout.index.__getitem__)
    others = [h for h in doors if h != target]
    P, V = np.zeros((n, 2)), np.zeros((n, 2))
    jitter = 0.5 - RADIUS - 0.01
    for i in range(n):
        if others and rng.random() < 0.2:
            h = others[int(rng.integers(len(others)))]
            hx, hy = physics.cell_center(layout, h)
            inside = [c for c in layout.neighbours(h) if c in layout.rooms[room]][0]
            ix, iy = physics.cell_center(layout, inside)
            P[i] = (hx, hy)
            V[i] = np.array([ix - hx, iy - hy]) * rng.uniform(0.5, MAX_SPEED)
        else:
            c = cells[int(rng.integers(len(cells)))]
            P[i] = np.array(physics.cell_center(layout, c)) + rng.uniform(-jitter, jitter, 2)
            r, th = rng.uniform(0, 1.0), rng.uniform(0, 2 * np.pi)
            V[i] = r * np.array([np.cos(th), np.sin(th)])
    return P, V


def planner_path(layout: Layout, room: int, start: Cell, target: Cell) -> list[Cell]:
    """Shortest cell path from ``start`` to ``target`` through the room's cells (BFS on the layout graph)."""
    allowed = layout.rooms[room] | {target}
    prev = {start: None}
    queue = deque([start])
    while queue:
        cell = queue.popleft()
        if cell == target:
            break
        for n in layout.neighbours(cell):
            if n in allowed and n not in prev:
                prev[n] = cell
                queue.append(n)
    path = [target]
    while prev[path[-1]] is not None:
        path.append(prev[path[-1]])
    return path[::-1]


def demonstration(layout: Layout, waypoints: np.ndarray, duration: float, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Smooth demo through waypoints: two rounds of corner cutting, then arc-length resampling on a smoothstep clock."""
    pts = np.asarray(waypoints, float)
    for _ in range(2):
        if len(pts) > 2:
            q = 0.75 * pts[:-1] + 0.25 * pts[1:]
            r = 0.25 * pts[:-1] + 0.75 * pts[1:]
            pts = np.vstack([pts[:1], np.stack([q, r], 1).reshape(-1, 2)[1:-1], pts[-1:]])
    seg = np.linalg.norm(np.diff(pts, axis=0), axis=1)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    t = np.arange(int(round(duration / dt)) + 1) * dt
    u = t / duration
    along = (3 * u ** 2 - 2 * u ** 3) * s[-1]          # smoothstep: zero speed at both ends
    Y = np.stack([np.interp(along, s, pts[:, d]) for d in range(2)], axis=1)
    return t, Y


def imitated_dmp(layout: Layout, room: int, target: Cell, rng: np.random.Generator, n_demos: int = 8) -> DMP:
    """A DMP imitated from planner demonstrations out of ``n_demos`` room cells, its goal at ``target``'s centre."""
    cells = [c for c in sorted(layout.rooms[room], key=layout.index.__getitem__) if c != target]
    picks = rng.choice(len(cells), size=min(n_demos, len(cells)), replace=False)
    goal = np.array(physics.cell_center(layout, target))
    ts, Ys = [], []
    for i in sorted(picks.tolist()):
        path = planner_path(layout, room, cells[i], target)
        t, Y = demonstration(layout, [physics.cell_center(layout, c) for c in path], DMP_DURATION, DT)
        ts.append(t)
        Ys.append(Y)
    dmp = DMP(2, n_basis=DMP_BASIS, duration=DMP_DURATION, dt=DT, kp=DMP_KP, kd=1.0, feedforward=0.0)
    dmp.imitate(ts, Ys, ridge=1e-6)
    dmp.goal = goal
    return dmp


# ---------------------------------------------------------------- skills as batched policies
def wrap(skill) -> VelocityCommand:
    """The world-action adapter of each skill kind (see :mod:`skills.hallway`)."""
    if isinstance(skill, DMP):
        return VelocityCommand(skill, MAX_SPEED, feedback=1.0)
    return VelocityCommand(skill, MAX_SPEED, feedback=0.0, obs_dims=4)


def population_policy(skill, thetas: np.ndarray, P0: np.ndarray, V0: np.ndarray, horizon: int):
    """``policy(k, P, V)`` for every (parameter row, start) pair — equal to ``wrap(skill).act`` member by member."""
    m = len(P0)
    rows = np.repeat(thetas, m, axis=0)
    if isinstance(skill, DMP):
        starts, vels = np.tile(P0, (len(thetas), 1)), np.tile(V0, (len(thetas), 1))
        Yd, Vd = skill.rollout_batch(rows, t_end=horizon * DT, start=starts, start_velocity=vels,
                                     return_velocity=True)
        kp = skill.kp

        def policy(k, P, V):
            return (kp * (Yd[:, k] - P) + Vd[:, k]) / MAX_SPEED
        return policy

    def policy(k, P, V):
        return skill.batch_act(rows, np.hstack([P, V])) / MAX_SPEED
    return policy


def option_geometry(layout: Layout, index: int):
    """``(room, target, doors, target region, away region)`` of hallway option ``index``."""
    room, target, init, term = hallway_regions(layout)[index]
    doors = [h for h in layout.hallways if room in layout.hallway_rooms[h]]
    away_cells = [c for c in layout.cells if c != target and term(np.array(physics.cell_center(layout, c)))]
    return room, target, doors, at_hallway(layout, target), in_cells(layout, away_cells, name="away")


def success_rate(layout: Layout, skill, index: int, n: int, time_limit: int, rng: np.random.Generator) -> float:
    """Fraction of ``n`` fresh start states from which the skill reaches its hallway."""
    room, target, doors, hit, away = option_geometry(layout, index)
    P0, V0 = sample_starts(layout, room, doors, target, n, rng)
    policy = population_policy(skill, skill.get_params()[None], P0, V0, time_limit)
    success, _, _ = rollout_batch(layout, policy, P0, V0, hit, away, time_limit)
    return float(success.mean())


def train_skill(layout: Layout, kind: str, index: int, config: ContinuousConfig, rng: np.random.Generator):
    """Build (imitate or initialise) and CEM-refine skill ``index``; return it with its training record."""
    room, target, doors, hit, away = option_geometry(layout, index)
    goal = np.array(physics.cell_center(layout, target))
    if kind == "dmp":
        skill = imitated_dmp(layout, room, target, rng)
        sigma = 0.3 * skill.param_scale()
    else:
        skill = StableLinearPolicy(dim=2, gain=1.0, gain_scale=0.5, target_scale=0.3)
        skill.set_params(np.concatenate([np.log([2.0, 2.0, 0.05, 0.05]), goal]))
        sigma = skill.param_scale()
    used = [0]
    T = config.time_limit

    def evaluate(thetas: np.ndarray, P0: np.ndarray, V0: np.ndarray) -> np.ndarray:
        success, steps, n_steps = rollout_batch(layout, population_policy(skill, thetas, P0, V0, T),
                                                np.tile(P0, (len(thetas), 1)), np.tile(V0, (len(thetas), 1)),
                                                hit, away, T)
        used[0] += n_steps
        score = success * (1.0 + 0.2 * (1.0 - steps / T))     # reach it first; sooner is a tie-breaker
        return score.reshape(len(thetas), -1).mean(axis=1)

    def fitness(thetas: np.ndarray) -> np.ndarray:             # fresh starts every generation
        return evaluate(thetas, *sample_starts(layout, room, doors, target, config.train_starts, rng))

    initial = skill.get_params()
    if config.es_generations:
        opt = CEM(initial, sigma=sigma, popsize=config.es_popsize, seed=int(rng.integers(2**31)))
        result = maximize(None, opt, max_iter=config.es_generations, batch=fitness, progress=False)
        # model selection on validation starts (their steps count as training): keep the refinement only if better
        val = sample_starts(layout, room, doors, target, 2 * config.train_starts, rng)
        before, after = evaluate(np.stack([initial, result.x]), *val)
        skill.set_params(result.x if after > before else initial)
    else:
        before = after = evaluate(initial[None], *sample_starts(layout, room, doors, target,
                                                                config.train_starts, rng))[0]
    return skill, {"option": index, "room": room, "hallway": str(target), "fitness_initial": float(before),
                   "fitness_final": float(max(before, after)), "refined": bool(after > before),
                   "training_steps": used[0]}


def skill_path(kind: str, index: int, directory: Path = TRAINED_DIR) -> Path:
    return directory / f"{kind}_{index}.npz"


def train_skills(config: ContinuousConfig, layout: Layout = FOUR_ROOMS, directory: Path | None = TRAINED_DIR,
                 progress: bool = True) -> tuple[list, list[dict]]:
    """Train the eight skills of ``config.skills``, measure them on held-out starts, save them to ``directory``."""
    rng = np.random.default_rng(config.seed)
    n = len(hallway_regions(layout))
    skills, records = [], []
    for i in tqdm(range(n), desc=f"training {config.skills} skills", disable=not progress):
        skill, rec = train_skill(layout, config.skills, i, config, rng)
        rec["heldout_success"] = success_rate(layout, skill, i, config.heldout_starts, config.time_limit,
                                              np.random.default_rng(10_000 + i))
        skills.append(skill)
        records.append(rec)
    if directory is not None:
        directory.mkdir(parents=True, exist_ok=True)
        for i, s in enumerate(skills):
            s.save(skill_path(config.skills, i, directory))
        meta = {"kind": config.skills, "training_steps": int(sum(r["training_steps"] for r in records)),
                "skills": records, "config": {k: v for k, v in asdict(config).items()
                                              if k in ("seed", "es_generations", "es_popsize", "train_starts",
                                                       "heldout_starts", "time_limit")}}
        (directory / f"{config.skills}.json").write_text(json.dumps(meta, indent=2) + "\n", encoding="utf-8")
    return skills, records


def load_skills(kind: str = "dmp", directory: Path = TRAINED_DIR) -> tuple[list, dict]:
    """The shipped (or regenerated) skills of ``kind`` in option order, and their training record."""
    cls = DMP if kind == "dmp" else StableLinearPolicy
    meta_path = directory / f"{kind}.json"
    if not meta_path.exists():
        raise FileNotFoundError(f"no trained {kind} skills in {directory}: run "
                                f"`python examples/hallway_continuous.py --train --skills {kind}`")
    meta = json.loads(meta_path.read_text(encoding="utf-8"))
    skills = [cls.load(skill_path(kind, i, directory)) for i in range(len(meta["skills"]))]
    return skills, meta


def make_options(skills: list, layout: Layout = FOUR_ROOMS, time_limit: int = 60,
                 goal: Cell | None = None) -> list[Option]:
    """The eight continuous hallway options around ``skills`` (ordered as :func:`hallway_regions`).

    A ``goal`` inside a room (not a hallway, e.g. G2) adds a ninth option that the
    hallway options cannot replace: a DMP imitated from planner paths to the goal
    cell (no env step), initiation = the goal's room or its hallways, termination =
    the goal cell (the episode ends there) or away from the room.
    """
    regions = hallway_regions(layout)
    if len(skills) != len(regions):
        raise ValueError(f"{len(skills)} skills for {len(regions)} hallway options")
    options = [Option.from_skill(wrap(s), init, term, time_limit, name=f"room {room} -> hallway {target}")
               for s, (room, target, init, term) in zip(skills, regions)]
    if goal is not None and layout.room_of(goal) is not None:
        room = layout.room_of(goal)
        doors = [h for h in layout.hallways if room in layout.hallway_rooms[h]]
        init = in_room(layout, room)
        for h in doors:
            init = init | at_hallway(layout, h)
        away = [c for c in layout.cells if layout.room_of(c) not in (room, None)
                or (c in layout.hallway_rooms and c not in doors)]
        term = in_cells(layout, [goal], name=f"at goal {goal}") | in_cells(layout, away, name="away")
        dmp = imitated_dmp(layout, room, goal, np.random.default_rng(0))
        options.append(Option.from_skill(wrap(dmp), init, term, time_limit, name=f"room {room} -> goal {goal}"))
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
    hist = run_high_level(env, learner, config.episodes, seed=seed, progress_bar=progress)
    evals = run_high_level(env, learner, config.eval_episodes, learn=False, deterministic=True, seed=seed + 10_000)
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
            a = learner.predict(obs, info["action_mask"])
            world.set_overlay(text=options[a].name)
            obs, r, term, trunc, info = env.step(a)
            done = term or trunc
        if term:
            break
    write_video(frames, path, fps=15)
    return {"frames": len(frames), "solved": bool(term), "path": str(path)}


def run(config: ContinuousConfig | None = None, run_dir: str | Path | None = None, progress: bool = True) -> dict:
    """Skills (load or train), options, the high-level learners over seeds; write the run folder."""
    from examples.plots import plot_curves, summary_table
    from examples.runs import RunFolder

    config = config or ContinuousConfig()
    run_dir = Path(run_dir or Path("runs") / f"hallway-continuous-{time.strftime('%Y%m%d-%H%M%S')}")
    folder = RunFolder(run_dir, config, tensorboard=False)
    t0 = time.perf_counter()
    if config.train:
        skills, records = train_skills(config, progress=progress)
        skill_steps = int(sum(r["training_steps"] for r in records))
    else:
        skills, meta = load_skills(config.skills)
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
                folder.log_many([{"learner": name, "seed": seed, "episode": h["episode"], "steps": h["steps"],
                                  "decisions": h["decisions"], "success": int(h["success"])} for h in res["history"]])
            bar.update()
    bar.close()

    window = max(1, min(10, config.episodes // 5))          # random starts: smooth over episodes
    kernel = np.ones(window) / window
    curves = {n: np.array([np.convolve([h["steps"] for h in r["history"]], kernel, mode="valid") for r in rs])
              for n, rs in results.items()}
    plot_curves(curves, run_dir / "learning.png", xlabel="high-level episode",
                ylabel=f"primitive steps to the goal ({window}-episode mean)",
                title=f"Continuous four rooms, {config.skills} hallway options", logy=True,
                x=np.arange(window, config.episodes + 1))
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


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="skillworks hallway --world continuous", description=__doc__.split("\n\n")[0],
                                formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    d = ContinuousConfig()
    p.add_argument("--skills", default=d.skills, choices=SKILL_KINDS, help="skill kind behind the options")
    p.add_argument("--goal", default=d.goal, choices=sorted(GOALS),
                   help="G1: the east hallway; G2: mid lower-right room (adds a goal option)")
    p.add_argument("--start", default=d.start, choices=list(STARTS),
                   help="random: any free cell; corner: the paper's start in the upper-left room")
    p.add_argument("--train", action="store_true", help="retrain the skills (and overwrite skills/trained/)")
    p.add_argument("--seeds", type=int, default=d.seeds, help="seeds per high-level learner")
    p.add_argument("--seed", type=int, default=d.seed, help="first seed")
    p.add_argument("--episodes", type=int, default=d.episodes, help="high-level learning episodes")
    p.add_argument("--eval-episodes", type=int, default=d.eval_episodes, dest="eval_episodes")
    p.add_argument("--learners", nargs="+", default=list(d.learners), choices=LEARNERS)
    p.add_argument("--es-generations", type=int, default=d.es_generations, dest="es_generations")
    p.add_argument("--es-popsize", type=int, default=d.es_popsize, dest="es_popsize")
    p.add_argument("--no-gif", action="store_false", dest="gif", help="skip the GIF of a solved episode")
    p.add_argument("--run-dir", default=None, help="run folder (default runs/hallway-continuous-<time>)")
    p.add_argument("--quiet", action="store_true", help="no progress bars")
    return p


def main(argv: list[str] | None = None) -> dict:
    return run_from_args(ContinuousConfig, run, build_parser().parse_args(argv))


if __name__ == "__main__":
    main()
