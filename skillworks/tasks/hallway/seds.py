"""SEDS against DMP hallway skills: the same planner demonstrations, starts inside and far outside their region.

For every continuous hallway option of the four rooms (:func:`options.regions.hallway_regions`,
Sutton, Precup & Singh 1999) and every seed:

1. **Demonstrations.**  ``n_demos`` planner paths (:func:`skillworks.tasks.hallway.skills.planner_path`, smoothed
   by :func:`skillworks.tasks.hallway.skills.demonstration` over ``DMP_DURATION`` s) from room cells drawn among the
   ``near_fraction`` of the room's cells closest to the hallway (by planner path length) — the
   same paths :func:`skillworks.tasks.hallway.skills.imitated_dmp` imitates, from a part of the room only, so that
   the rest of the room lies outside the demonstrations.
2. **Skills.**  A :class:`~skills.seds.SEDS` (Khansari-Zadeh & Billard 2011) fitted to them with
   its attractor at the hallway's centre, and the DMP :func:`~skillworks.tasks.hallway.skills.imitated_dmp` builds
   from them (same basis, duration and gain; imitation only, no CEM refinement), both wrapped
   with ``Option.from_skill`` (the DMP through :func:`skills.velocity.velocity_skill`) with the
   option's initiation, termination and time limit.
3. **Starts.**  *Held-out in-region*: uniform positions in the room inside the bounding box of
   the demonstrated positions; *far*: uniform positions in the room outside that box grown by
   ``box_margin`` on every side.  Each start gets a random velocity of speed below 1 (as
   :func:`skillworks.tasks.hallway.skill_training.sample_starts`); *door*: at each other hallway of
   the room (in the option's initiation set, beyond the room's walls), moving into the room
   at 0.5, 1 and 2 units/s.
4. **Success**: the option, run by :func:`options.execution.run_option` in
   :class:`~worlds.four_rooms.FourRoomsEnv`, stops inside its target hallway (not away from the
   room, not at its time limit).

:func:`run` returns the success fractions of both skills on the three sets of starts, pooled over
options and seeds and per seed, and SEDS's mean relative velocity error on its demonstrations
(``Σ‖ẋ − f(x)‖²/Σ‖ẋ‖²``, :attr:`skills.seds.SEDS.fit_error`).
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass

import numpy as np
from tqdm.auto import tqdm

from options.execution import run_option
from options.option import Option
from options.regions import hallway_regions
from skills.dmp import DMP
from skillworks.tasks.hallway.skills import dmp_from_demonstrations, planner_demonstrations, planner_path
from skills.velocity import MAX_SPEED
from skills.velocity import velocity_skill
from skills.seds import SEDS
from worlds import physics
from worlds.four_rooms import FourRoomsEnv
from worlds.layout import Cell, Layout
from worlds.layouts import FOUR_ROOMS

from skillworks.commands import check_ranges
from skillworks.tasks.hallway.skill_training import RADIUS, option_geometry

__all__ = ["SedsHallwayConfig", "hallway_demonstrations", "fit_skills", "room_starts", "door_starts", "success",
           "run"]

JITTER = 0.5 - RADIUS - 0.01
"""Largest offset of a start from its cell's centre (the disk stays clear of the walls)."""
DOOR_SPEEDS = (0.5, 1.0, 2.0)
"""Speeds (units/s) of the starts at a room's other hallways, moving into the room."""
KINDS = ("seds", "dmp")
WHERE = ("heldout", "far", "door")
"""The skills compared and the three sets of starts (module docstring)."""


@dataclass
class SedsHallwayConfig:
    """Settings of the SEDS-versus-DMP hallway comparison (defaults: about 30 s on 2 cores)."""

    seeds: int = 5
    """Independent draws of demonstrations and starts."""
    seed: int = 0
    """Root seed (every draw and fit derives from it)."""
    options: tuple[int, ...] = tuple(range(8))
    """Hallway options, indices into :func:`options.regions.hallway_regions`."""
    n_demos: int = 4
    """Planner demonstrations per option."""
    near_fraction: float = 0.5
    """Demonstrations start among this fraction of the room's cells nearest to the hallway."""
    n_components: int = 3
    """Gaussian components of SEDS."""
    margin: float = 0.5
    """SEDS's least contraction rate δ (1/s): ``V̇ ≤ −δ‖ξ − ξ*‖²``, a field closer to radial as δ grows
    (picked among 0.05, 0.2, 0.5 on the default seeds: smaller δ imitates closer, and walls trap it more)."""
    speed_gain: float = 2.0
    """Factor on the SEDS velocity before saturation at the world's speed."""
    heldout_starts: int = 20
    """In-region starts per option and seed."""
    far_starts: int = 20
    """Far starts per option and seed."""
    box_margin: float = 0.5
    """Far starts lie this far (world units) outside the demonstrations' bounding box."""
    time_limit: int = 60
    """Time limit of an option (primitive steps)."""

    def __post_init__(self):
        self.options = tuple(self.options)
        check_ranges(self, positive=("seeds", "n_demos", "n_components", "heldout_starts", "far_starts", "time_limit"),
                     non_negative=("box_margin",), discounts=("near_fraction",))
        for name in ("margin", "speed_gain"):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name} must be positive, got {getattr(self, name)!r}")


def hallway_demonstrations(layout: Layout, room: int, target: Cell, rng: np.random.Generator, n_demos: int,
                           near_fraction: float) -> tuple[list[np.ndarray], list[np.ndarray]]:
    """``(ts, Ys)``: planner demonstrations to ``target`` from ``n_demos`` cells among the nearest ``near_fraction``."""
    cells = [c for c in sorted(layout.rooms[room], key=layout.index.__getitem__) if c != target]
    length = {c: len(planner_path(layout, room, c, target)) for c in cells}
    near = sorted(cells, key=lambda c: (length[c], layout.index[c]))[:max(1, int(round(near_fraction * len(cells))))]
    picks = rng.choice(len(near), size=min(n_demos, len(near)), replace=False)
    return planner_demonstrations(layout, room, [near[i] for i in sorted(picks.tolist())], target)


def fit_skills(layout: Layout, index: int, config: SedsHallwayConfig,
               rng: np.random.Generator) -> tuple[SEDS, DMP, np.ndarray]:
    """SEDS and the imitated DMP of option ``index`` from one draw of demonstrations, and their box ``[lo, hi]``."""
    room, target, _, _, _ = option_geometry(layout, index)
    ts, Ys = hallway_demonstrations(layout, room, target, rng, config.n_demos, config.near_fraction)
    goal = np.array(physics.cell_center(layout, target))
    seds = SEDS(2, config.n_components, margin=config.margin, action_scale=MAX_SPEED, speed_gain=config.speed_gain,
                seed=int(rng.integers(2**31)))
    seds.fit(ts, Ys, attractor=goal)
    dmp = dmp_from_demonstrations(ts, Ys, goal)
    X = np.concatenate(Ys)
    return seds, dmp, np.stack([X.min(axis=0), X.max(axis=0)])


def room_starts(layout: Layout, room: int, box: np.ndarray, inside: bool, n: int, rng: np.random.Generator,
                box_margin: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """Up to ``n`` uniform room positions inside ``box`` (or outside it grown by ``box_margin``), speeds below 1.

    Rejection sampling over jittered cell positions; fewer than ``n`` rows (maybe none) when the
    region is (nearly) empty.
    """
    cells = sorted(layout.rooms[room], key=layout.index.__getitem__)
    centres = np.array([physics.cell_center(layout, c) for c in cells])
    lo, hi = (box[0], box[1]) if inside else (box[0] - box_margin, box[1] + box_margin)
    overlap = np.all((centres + JITTER >= lo) & (centres - JITTER <= hi), axis=1)
    possible = overlap if inside else ~np.all((centres - JITTER >= lo) & (centres + JITTER <= hi), axis=1)
    if not possible.any():
        return np.zeros((0, 2)), np.zeros((0, 2))
    pool = centres[possible]
    P = []
    for _ in range(200 * n):
        p = pool[int(rng.integers(len(pool)))] + rng.uniform(-JITTER, JITTER, 2)
        if bool(np.all((p >= lo) & (p <= hi))) == inside:
            P.append(p)
            if len(P) == n:
                break
    P = np.array(P).reshape(-1, 2)
    r, th = rng.uniform(0, 1.0, len(P)), rng.uniform(0, 2 * np.pi, len(P))
    return P, r[:, None] * np.stack([np.cos(th), np.sin(th)], axis=1)


def success(env: FourRoomsEnv, option: Option, target: Cell, hit, P: np.ndarray, V: np.ndarray,
            rng: np.random.Generator) -> np.ndarray:
    """Whether ``option``, started at each ``(P[i], V[i])`` in ``env`` (its goal: ``target``), stops inside ``hit``."""
    out = np.zeros(len(P), dtype=bool)
    for i, (p, v) in enumerate(zip(P, V)):
        obs, _ = env.reset(options={"position": tuple(p), "velocity": tuple(v), "goal": target})
        result = run_option(env, obs, option, 1.0, rng)
        out[i] = bool(hit(result.next_obs))
    return out


def door_starts(layout: Layout, room: int, target: Cell) -> tuple[np.ndarray, np.ndarray]:
    """Starts at the centre of each other hallway of ``room``, moving into the room at 0.5, 1 and 2 units/s."""
    P, V = [], []
    for h in layout.hallways:
        if h != target and room in layout.hallway_rooms[h]:
            hx, hy = physics.cell_center(layout, h)
            ix, iy = physics.cell_center(layout, next(c for c in layout.neighbours(h) if c in layout.rooms[room]))
            for speed in DOOR_SPEEDS:
                P.append((hx, hy))
                V.append((speed * (ix - hx), speed * (iy - hy)))
    return np.array(P).reshape(-1, 2), np.array(V).reshape(-1, 2)


def run(config: SedsHallwayConfig | None = None, layout: Layout = FOUR_ROOMS, progress: bool = False) -> dict:
    """Fit, wrap and evaluate both skills for every option and seed (module docstring); the success fractions.

    ``<kind>_<where>_success`` pools every option and seed (``kind``: ``seds``, ``dmp``;
    ``where``: ``heldout``, ``far``, ``door``), ``<kind>_<where>_per_seed`` per seed,
    ``<where>_starts`` counts the starts.
    """
    config = config or SedsHallwayConfig()
    regions = hallway_regions(layout)
    for i in config.options:
        if isinstance(i, bool) or not isinstance(i, int) or not 0 <= i < len(regions):
            raise ValueError(f"options must hold indices in [0, {len(regions)}), got {i!r}")
    env = FourRoomsEnv(layout, max_episode_steps=10 * config.time_limit)
    env.reset(seed=config.seed)
    run_rng = np.random.default_rng(config.seed)            # run_option's (the terminations are deterministic)
    hits = {(kind, where): [] for kind in KINDS for where in WHERE}
    per_seed = {key: [] for key in hits}
    fit_errors = []
    seeds = np.random.SeedSequence(config.seed).spawn(config.seeds)
    for seq in tqdm(seeds, desc="SEDS and DMP seeds", leave=False, disable=not progress):
        rng = np.random.default_rng(seq)
        this = {key: [] for key in hits}
        for index in config.options:
            room, target, init, term = regions[index]
            hit = option_geometry(layout, index)[3]
            seds, dmp, box = fit_skills(layout, index, config, rng)
            fit_errors.append(seds.fit_error)
            starts = {"heldout": room_starts(layout, room, box, True, config.heldout_starts, rng),
                      "far": room_starts(layout, room, box, False, config.far_starts, rng, config.box_margin),
                      "door": door_starts(layout, room, target)}
            name = f"room {room} -> hallway {target}"
            for kind, skill in zip(KINDS, (seds, velocity_skill(dmp))):
                option = Option.from_skill(skill, init, term, config.time_limit, name=f"{kind}: {name}")
                for where, (P, V) in starts.items():
                    this[kind, where].append(success(env, option, target, hit, P, V, run_rng))
        for key, found in this.items():
            pooled = np.concatenate(found)
            hits[key].append(pooled)
            per_seed[key].append(float(pooled.mean()) if pooled.size else float("nan"))
    summary = {"config": asdict(config), "seds_fit_error_mean": float(np.mean(fit_errors))}
    for (kind, where), found in hits.items():
        pooled = np.concatenate(found)
        summary[f"{kind}_{where}_success"] = float(pooled.mean()) if pooled.size else float("nan")
        summary[f"{kind}_{where}_per_seed"] = per_seed[kind, where]
        summary[f"{where}_starts"] = int(pooled.size)
    return summary


if __name__ == "__main__":
    print(json.dumps(run(), indent=2))
