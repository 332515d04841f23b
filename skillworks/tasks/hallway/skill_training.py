"""Training the continuous hallway skills: a whole population of disks in one pymunk space.

The skills of :mod:`skillworks.tasks.hallway.continuous` (one per room and hallway of
that room) are trained here:

* ``dmp``: a 2-D :class:`~skills.dmp.DMP` imitated from planner paths
  (:func:`skillworks.tasks.hallway.skills.imitated_dmp`), then refined by CEM on reaching its hallway from
  start states sampled afresh each generation in the room (the refinement is kept only if
  it scores better on validation starts); it tracks its desired trajectory with
  ``a·v_max = k_p·(y_d − p) + ẏ_d``;
* ``stable_linear``: the structured policy ``v = diag(e^θ)·(t − s)`` of
  :class:`~skills.policies.StableLinearPolicy` (gains and target searched) trained by CEM.

Training rolls out a whole population at once (:class:`DiskBatch`): many disks in one
pymunk space that do not collide with each other, built from the same
:mod:`worlds.physics` pieces as :class:`~worlds.four_rooms.FourRoomsEnv`.  Every skill's
success rate (reaching its hallway before leaving the room or its time limit) is measured
from held-out start states.  :func:`train_skills` saves them to a folder of the caller's
(the run folder): :func:`skillworks.tasks.hallway.skills.load_hallway_skills` reads such a folder back.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any, Protocol

import numpy as np
import pymunk
from tqdm.auto import tqdm

from options.regions import at_hallway, hallway_regions, in_cells
from skills.dmp import DMP
from skillworks.tasks.hallway.skills import DT, imitated_dmp, skill_file
from skills.velocity import MAX_SPEED, clip_disk_batch
from skills.optimizers import CEM, maximize
from skills.policies import StableLinearPolicy
from worlds import physics
from worlds.layout import Cell, Layout
from worlds.layouts import FOUR_ROOMS

__all__ = ["TrainingSettings", "DiskBatch", "rollout_batch", "sample_starts", "population_policy", "option_geometry",
           "success_rate", "train_skill", "train_skills"]


class TrainingSettings(Protocol):
    """What skill training reads of a configuration (:class:`~skillworks.tasks.hallway.continuous.ContinuousConfig`)."""

    skills: str
    seed: int
    time_limit: int
    train_starts: int
    heldout_starts: int
    es_generations: int
    es_popsize: int

SUBSTEPS, RADIUS = 10, 0.25
"""Physics substeps per step and the disk's radius, as in :class:`~worlds.four_rooms.FourRoomsEnv`."""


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


# ---------------------------------------------------------------- start states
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


# ---------------------------------------------------------------- skills as batched policies, CEM
def population_policy(skill, thetas: np.ndarray, P0: np.ndarray, V0: np.ndarray, horizon: int):
    """``policy(k, P, V)`` for every (parameter row, start) pair — equal to ``velocity_skill(skill).act`` member by member."""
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


def train_skill(layout: Layout, kind: str, index: int, config: TrainingSettings, rng: np.random.Generator):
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


def train_skills(config: TrainingSettings, layout: Layout = FOUR_ROOMS, directory: str | os.PathLike | None = None,
                 progress: bool = True) -> tuple[list, list[dict]]:
    """Train the eight skills of ``config.skills``, measure them on held-out starts, save them to ``directory``.

    ``directory`` (``None``: not saved) gets ``<kind>_<i>.npz`` and ``<kind>.json``, the layout
    :func:`skillworks.tasks.hallway.skills.load_hallway_skills` reads.
    """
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
        directory = Path(directory)
        directory.mkdir(parents=True, exist_ok=True)
        for i, s in enumerate(skills):
            s.save(directory / skill_file(config.skills, i))
        meta = {"kind": config.skills, "training_steps": int(sum(r["training_steps"] for r in records)),
                "skills": records, "config": {k: getattr(config, k) for k in ("seed", "time_limit", "es_generations",
                                                                            "es_popsize", "train_starts", "heldout_starts")}}
        (directory / f"{config.skills}.json").write_text(json.dumps(meta, indent=2) + "\n", encoding="utf-8")
    return skills, records
