"""A model-based continuous hallway skill from a few episodes, beside the DMP and CEM hallway skills.

For one continuous hallway option of the four rooms (:func:`options.regions.hallway_regions`,
Sutton, Precup & Singh 1999):

1. **Exploration.**  One episode of ``explore_steps`` smooth random commands
   ``a_t = clip_disk(ρ a_{t−1} + σ ε_t)``, ``ε_t ~ N(0, I)``, from the room's centre cell in
   :class:`~worlds.four_rooms.FourRoomsEnv` (smooth, so that most velocity changes stay within what
   the drive's force limit reaches in one step).
2. **Model.**  :class:`skills.dynamics.LinearGaussianModel` fitted to the transitions of the state
   ``s = (x, y, v_x, v_y)`` whose disk stays ``max_speed·dt`` clear of every wall:
   ``s' = A s + B a + c``.  The drive pulls the velocity to ``max_speed·a`` with acceleration at most
   ``accel`` (:mod:`worlds.four_rooms`), so while ``‖max_speed·a − v‖ ≤ accel·dt`` the next velocity is
   exactly ``max_speed·a`` (linear) and the position falls short of ``x + dt·v'`` by the ramp
   ``‖Δv‖²/(2·accel) ≤ accel·dt²/2 = 0.1`` units, the one non-linear term left in the open.  The
   walls, larger velocity changes (force-limited) and the unit-disk clip of the command are **not**
   in the model.
3. **Skill** (:class:`ModelMPCSkill`).  At ``reset`` the planner path from the start's cell to the
   hallway (:func:`skillworks.tasks.hallway.skills.planner_path`, through cell centres, so it keeps clear of the
   walls the model does not know) is smoothed and timed by :func:`skillworks.tasks.hallway.skills.demonstration`
   over ``path length / reference_speed`` seconds; the skill is :class:`skills.lqr.MPC` (receding-
   horizon iLQR, Tassa, Erez & Todorov 2012) on the fitted model, tracking that reference with
   ``J = Σ (s_t − r_t)ᵀQ(s_t − r_t) + u_tᵀRu_t``, commands boxed to ``[−1, 1]²``.
4. **Refit.**  While the option reaches its hallway from fewer than ``goal`` of the held-out starts,
   one more episode of the skill from a fresh training start is run, its transitions added and the
   model refitted.

Held-out starts and the success test are those of :mod:`skillworks.tasks.hallway.seds`
(:func:`~skillworks.tasks.hallway.seds.room_starts` over the whole room, speeds below 1;
:func:`~skillworks.tasks.hallway.seds.success`: the option, run by
:func:`options.execution.run_option`, stops inside its hallway).  The same counting is applied to
the peers (:func:`peer_episodes`): the imitated DMP (:func:`skillworks.tasks.hallway.skills.imitated_dmp`: planner
demonstrations, no interaction) and the CEM-trained :class:`~skills.policies.StableLinearPolicy`
start from the initial parameters of
:func:`skillworks.tasks.hallway.skill_training.train_skill`; each CEM generation costs
``popsize × train_starts`` episodes.  A third peer, ``stable_linear_room``, starts the policy's target
at the room's centre instead (it is not told where the hallway is).  Held-out evaluations are not
counted for any skill.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from options.option import Option
from options.regions import hallway_regions
from skills.dynamics import LinearGaussianModel, TransitionBuffer
from skillworks.tasks.hallway.skills import DT, demonstration, imitated_dmp, planner_path
from skills.velocity import MAX_SPEED
from skills.velocity import clip_disk_batch, velocity_skill
from skills.lqr import MPC, MPCConfig, QuadraticCost
from skills.optimizers import CEM
from skills.policies import StableLinearPolicy
from worlds import physics
from worlds.four_rooms import FourRoomsEnv
from worlds.layout import Cell, Layout
from worlds.layouts import FOUR_ROOMS

from skillworks.commands import check_ranges
from skillworks.tasks.hallway.skill_training import RADIUS, option_geometry, population_policy, rollout_batch, sample_starts
from skillworks.tasks.hallway.seds import JITTER, room_starts, success

__all__ = ["MicrodataHallwayConfig", "PathMPCSkill", "ModelMPCSkill", "explore", "fit_model", "whole_room_starts",
           "model_based_episodes", "peer_episodes", "run", "check_option"]

REFERENCE_SAMPLES = 400
"""Points of the smoothed path that the reference walks by arc length."""
PEER_KINDS = ("dmp", "stable_linear", "stable_linear_room")
"""The peer skills: the imitated DMP refined by CEM; the stable linear policy trained by CEM from its target
at the hallway (as ``train_skill``), and from its target at the room's centre (not told where the hallway is)."""
ROOM_TARGET_SPREAD = 1.5
"""CEM's initial standard deviation of the target (units) when it starts at the room's centre."""


@dataclass
class MicrodataHallwayConfig:
    """Settings of the model-based hallway skill and of the episode count to the held-out goal."""

    seed: int = 0
    """Root seed (exploration, training and held-out starts derive from it)."""
    options: tuple[int, ...] = (0,)
    """Hallway options, indices into :func:`options.regions.hallway_regions`."""
    explore_steps: int = 60
    """Length of the random-command episode."""
    explore_rho: float = 0.8
    """``ρ``: correlation of successive exploration commands."""
    explore_sigma: float = 0.3
    """``σ``: standard deviation of the exploration noise."""
    lam: float = 1e-6
    """Ridge penalty of the linear model."""
    horizon: int = 10
    """MPC planning horizon (steps)."""
    iterations: int = 3
    """iLQR iterations per replan (warm-started; one solves the unconstrained linear-quadratic case)."""
    position_weight: float = 10.0
    """``Q`` on the position error (``R = I``, ``Q`` on the velocity error 1)."""
    reference_speed: float = 1.5
    """Speed (units/s) along the reference path (the longest room path, about 8 units, then takes 5.3 s
    of the 6 s time limit)."""
    heldout_starts: int = 20
    """Held-out starts per option."""
    goal: float = 0.9
    """Held-out success fraction that stops the count."""
    time_limit: int = 60
    """Time limit of an option (primitive steps)."""
    max_episodes: int = 10
    """Episodes of the model-based loop before giving up (the random one included)."""
    es_popsize: int = 8
    """CEM population of the peers."""
    train_starts: int = 10
    """Starts per CEM evaluation of the peers."""
    max_generations: int = 8
    """CEM generations of the peers before giving up."""

    def __post_init__(self):
        self.options = tuple(self.options)
        check_ranges(self, positive=("explore_steps", "horizon", "iterations", "heldout_starts", "time_limit",
                                     "max_episodes", "es_popsize", "train_starts"),
                     non_negative=("lam", "max_generations"), probabilities=("goal", "explore_rho"))
        for name in ("position_weight", "reference_speed", "explore_sigma"):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name} must be positive, got {getattr(self, name)!r}")
        for i in self.options:
            check_option(i, FOUR_ROOMS, "options")


def check_option(index: Any, layout: Layout, name: str = "index") -> int:
    """``index`` as an index into :func:`options.regions.hallway_regions` of ``layout``; else ``ValueError``."""
    n = len(hallway_regions(layout))
    if isinstance(index, (bool, np.bool_)) or not isinstance(index, (int, np.integer)) or not 0 <= index < n:
        raise ValueError(f"{name} must be a hallway option index in [0, {n}), got {index!r}")
    return int(index)


def _room_centre(layout: Layout, room: int) -> np.ndarray:
    """Centre of the room's cell nearest to the mean of its cell centres."""
    cells = sorted(layout.rooms[room], key=layout.index.__getitem__)
    centres = np.array([physics.cell_center(layout, c) for c in cells])
    return centres[int(np.argmin(np.linalg.norm(centres - centres.mean(axis=0), axis=1)))]


def explore(env: FourRoomsEnv, layout: Layout, room: int, steps: int, rng: np.random.Generator,
            rho: float = 0.8, sigma: float = 0.3) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``steps`` transitions ``(s, a, s')`` of ``a_t = clip_disk(ρ a_{t−1} + σ ε_t)`` from ``room``'s centre cell."""
    obs, _ = env.reset(options={"position": tuple(_room_centre(layout, room)), "velocity": (0.0, 0.0)})
    noise = sigma * rng.standard_normal((steps, 2))
    S, A, S2 = np.zeros((steps, 4)), np.zeros((steps, 2)), np.zeros((steps, 4))
    a = np.zeros(2)
    for t in range(steps):
        a = clip_disk_batch(rho * a + noise[t])
        S[t], A[t] = obs[:4], a
        obs, *_ = env.step(a.astype(np.float32))
        S2[t] = obs[:4]
    return S, A, S2


def fit_model(buffer: TransitionBuffer, layout: Layout = FOUR_ROOMS, lam: float = 1e-6) -> LinearGaussianModel:
    """The linear-Gaussian model ``s' = A s + B a + c`` of the transitions in ``buffer`` clear of the walls.

    A transition is kept when the disk, grown by ``max_speed·dt``, touches no wall at ``s`` and ``s'``.
    """
    S, A, S2 = buffer.arrays()
    walls, grown = physics.wall_rects(layout), RADIUS + MAX_SPEED * DT
    clear = (physics.disk_rect_penetration(S[:, :2], grown, walls) <= 0) & \
            (physics.disk_rect_penetration(S2[:, :2], grown, walls) <= 0)
    return LinearGaussianModel(lam).fit(S[clear], A[clear], S2[clear])


class PathMPCSkill:
    """MPC on a fitted linear model ``s' = A s + B a + c`` tracking a timed path (module docstring, step 3).

    A subclass gives :meth:`reference` (reference states from an observation); this base plans it at
    :meth:`reset` with the cost ``Σ (s−r)ᵀ diag(q, q, 1, 1)(s−r) + uᵀu``, ``q = position_weight``,
    commands boxed to ``[−1, 1]²``, and replans every ``replan_every`` steps.  ``act(obs)`` takes the
    world's observation (its first four entries ``(x, y, v_x, v_y)``) and returns a command in ``[−1, 1]²``.
    Subclasses set ``model``, ``config`` (``position_weight``, ``horizon``, ``iterations``,
    ``reference_speed``) and ``replan_every``.
    """

    model: LinearGaussianModel
    replan_every: int = 1
    mpc: MPC | None = None

    def dynamics(self, X: np.ndarray, U: np.ndarray) -> np.ndarray:
        """The model's mean next states ``X Aᵀ + U Bᵀ + c`` for rows ``X (N, 4)``, ``U (N, 2)``."""
        return X @ self.model.A.T + U @ self.model.B.T + self.model.c

    def reference(self, obs: np.ndarray) -> np.ndarray:
        """Reference states ``(L, 4)`` from the observation ``obs``."""
        raise NotImplementedError

    def timed_reference(self, points: np.ndarray) -> np.ndarray:
        """Reference states ``(L, 4)`` along ``points`` (at least two), walked at ``reference_speed``.

        The points are smoothed by :func:`skillworks.tasks.hallway.skills.demonstration`'s corner cutting and walked
        at constant speed by arc length, ``r_k = path(min(k·dt·speed, length))``; the velocity rows
        are its speed along the tangent (zero at the end).
        """
        _, curve = demonstration(points, 1.0, 1.0 / REFERENCE_SAMPLES)
        arc = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(curve, axis=0), axis=1))])
        speed = self.config.reference_speed
        steps = int(np.ceil(arc[-1] / (speed * DT)))
        along = np.minimum(np.arange(steps + 1) * speed * DT, arc[-1])
        Y = np.stack([np.interp(along, arc, curve[:, d]) for d in range(2)], axis=1)
        V = np.zeros_like(Y)
        V[:-1] = np.diff(Y, axis=0) / DT
        return np.hstack([Y, V])

    def reset(self, obs: Any = None) -> None:
        """Plan a fresh reference from the observation and restart the MPC."""
        if obs is None:
            raise ValueError(f"{type(self).__name__}.reset needs the observation (its position starts the reference)")
        o = np.asarray(obs, dtype=float).ravel()
        q = self.config.position_weight
        cost = QuadraticCost(np.diag([q, q, 1.0, 1.0]), np.eye(2), x_ref=self.reference(o))
        self.mpc = MPC(self.dynamics, cost, -1.0, 1.0,
                       MPCConfig(horizon=self.config.horizon, replan_every=self.replan_every,
                                 iterations=self.config.iterations))

    def act(self, obs: Any) -> np.ndarray:
        """The MPC command for ``obs`` (a command in ``[−1, 1]²``)."""
        o = np.asarray(obs, dtype=float).ravel()
        if self.mpc is None:
            self.reset(o)
        return self.mpc.act(o[:4]).astype(np.float32)


class ModelMPCSkill(PathMPCSkill):
    """:class:`PathMPCSkill` along the planner path inside ``room`` to its hallway ``target``."""

    def __init__(self, model: LinearGaussianModel, layout: Layout, room: int, target: Cell,
                 config: MicrodataHallwayConfig | None = None):
        if not isinstance(model, LinearGaussianModel) or model.state_dim is None:
            raise TypeError(f"model must be a fitted LinearGaussianModel, got {model!r}")
        if (model.state_dim, model.action_dim) != (4, 2):
            raise ValueError(f"model must map 4 states and 2 actions, got {model.state_dim} and {model.action_dim}")
        if isinstance(room, bool) or not isinstance(room, (int, np.integer)) or not 0 <= room < len(layout.rooms) \
                or target not in layout.hallways or room not in layout.hallway_rooms[target]:
            raise ValueError(f"room {room!r} and target {target!r} must be a room of the layout and one of its hallways")
        self.model, self.layout, self.room, self.target = model, layout, room, target
        self.config = config or MicrodataHallwayConfig()
        self.name = f"model-based MPC: room {room} -> hallway {target}"

    def reference(self, obs: Any) -> np.ndarray:
        """Reference states ``(L, 4)``: the smoothed planner path from the observed position (``obs[:2]``;
        a bare position works too) to the hallway, by :meth:`timed_reference`."""
        position = np.asarray(obs, float)[:2]
        path = planner_path(self.layout, self.room, physics.cell_of(self.layout, position), self.target)
        return self.timed_reference(np.array([position] + [physics.cell_center(self.layout, c) for c in path[1:]]))


def whole_room_starts(layout: Layout, room: int, n: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """``n`` uniform starts over the whole room (``seds_hallway.room_starts`` with the room's box), speeds below 1."""
    centres = np.array([physics.cell_center(layout, c) for c in layout.rooms[room]])
    box = np.stack([centres.min(axis=0) - JITTER, centres.max(axis=0) + JITTER])
    return room_starts(layout, room, box, True, n, rng)


def _heldout_success(env, layout, index, skill, starts, time_limit, rng) -> float:
    room, target, init, term = hallway_regions(layout)[index]
    hit = option_geometry(layout, index)[3]
    option = Option.from_skill(skill, init, term, time_limit)
    return float(success(env, option, target, hit, *starts, rng).mean())


def model_based_episodes(index: int, config: MicrodataHallwayConfig, layout: Layout = FOUR_ROOMS) -> dict:
    """Episodes of the model-based loop (module docstring) until option ``index`` meets ``config.goal``."""
    index = check_option(index, layout)
    seqs = np.random.SeedSequence([config.seed, index]).spawn(3)
    rng, held_rng, run_rng = (np.random.default_rng(s) for s in seqs)
    room, target, _, _ = hallway_regions(layout)[index]
    env = FourRoomsEnv(layout, max_episode_steps=10 * config.time_limit)
    env.reset(seed=config.seed)
    starts = whole_room_starts(layout, room, config.heldout_starts, held_rng)
    buffer = TransitionBuffer(4, 2)
    buffer.extend(*explore(env, layout, room, config.explore_steps, rng, config.explore_rho, config.explore_sigma))
    curve = []
    while True:
        model = fit_model(buffer, layout, config.lam)
        skill = ModelMPCSkill(model, layout, room, target, config)
        curve.append(_heldout_success(env, layout, index, skill, starts, config.time_limit, run_rng))
        if curve[-1] >= config.goal or len(curve) >= config.max_episodes:
            break
        P, V = whole_room_starts(layout, room, 1, rng)
        obs, _ = env.reset(options={"position": tuple(P[0]), "velocity": tuple(V[0]), "goal": target})
        skill.reset(obs)
        for _ in range(config.time_limit):
            a = skill.act(obs)
            nxt, *_ = env.step(a)
            buffer.add(obs[:4], a, nxt[:4])
            obs = nxt
            if physics.cell_of(layout, obs[:2]) not in layout.rooms[room]:
                break
    reached = curve[-1] >= config.goal
    return {"option": index, "episodes": len(curve) if reached else None, "success_curve": curve,
            "transitions": len(buffer)}


def peer_episodes(kind: str, index: int, config: MicrodataHallwayConfig, layout: Layout = FOUR_ROOMS) -> dict:
    """Episodes until the CEM mean of peer ``kind`` meets ``config.goal`` from the same held-out starts.

    ``dmp``: imitated from planner demonstrations (no interaction), then CEM; ``stable_linear``: CEM
    from :func:`~skillworks.tasks.hallway.skill_training.train_skill`'s initial parameters.  Each
    generation runs ``es_popsize × train_starts`` episodes (:func:`~skillworks.tasks.hallway.skill_training.rollout_batch`)
    scored as in ``train_skill``.
    """
    if kind not in PEER_KINDS:
        raise ValueError(f"kind must be one of {list(PEER_KINDS)}, got {kind!r}")
    index = check_option(index, layout)
    seqs = np.random.SeedSequence([config.seed, index]).spawn(3)
    held_rng, run_rng = np.random.default_rng(seqs[1]), np.random.default_rng(seqs[2])
    rng = np.random.default_rng(np.random.SeedSequence([config.seed, index, 1 + PEER_KINDS.index(kind)]))
    room, target, doors, hit, away = option_geometry(layout, index)
    env = FourRoomsEnv(layout, max_episode_steps=10 * config.time_limit)
    env.reset(seed=config.seed)
    starts = whole_room_starts(layout, room, config.heldout_starts, held_rng)
    if kind == "dmp":
        skill = imitated_dmp(layout, room, target, rng)
        sigma = 0.3 * skill.param_scale()
    else:
        if kind == "stable_linear":
            goal, spread = np.array(physics.cell_center(layout, target)), 0.3
        else:
            goal, spread = _room_centre(layout, room), ROOM_TARGET_SPREAD
        skill = StableLinearPolicy(dim=2, gain=1.0, gain_scale=0.5, target_scale=spread)
        skill.set_params(np.concatenate([np.log([2.0, 2.0, 0.05, 0.05]), goal]))
        sigma = skill.param_scale()
    opt = CEM(skill.get_params(), sigma=sigma, popsize=config.es_popsize, seed=int(rng.integers(2**31)))
    T, episodes, curve = config.time_limit, 0, []
    while True:
        skill.set_params(opt.mean)
        curve.append(_heldout_success(env, layout, index, velocity_skill(skill), starts, T, run_rng))
        if curve[-1] >= config.goal or len(curve) > config.max_generations:
            break
        X = opt.ask()
        P0, V0 = sample_starts(layout, room, doors, target, config.train_starts, rng)
        P, V = np.tile(P0, (len(X), 1)), np.tile(V0, (len(X), 1))
        won, steps, _ = rollout_batch(layout, population_policy(skill, X, P0, V0, T), P, V, hit, away, T)
        score = (won * (1.0 + 0.2 * (1.0 - steps / T))).reshape(len(X), -1).mean(axis=1)
        opt.tell(X, -score)
        episodes += len(P)
    reached = curve[-1] >= config.goal
    return {"option": index, "kind": kind, "episodes": episodes if reached else None, "success_curve": curve}


def run(config: MicrodataHallwayConfig | None = None, layout: Layout = FOUR_ROOMS, peers: bool = True) -> dict:
    """The episode counts of the model-based skill (and of both peers) for every option of ``config``."""
    config = config or MicrodataHallwayConfig()
    out: dict[str, Any] = {"config": asdict(config),
                           "model_based": [model_based_episodes(i, config, layout) for i in config.options]}
    if peers:
        for kind in PEER_KINDS:
            out[kind] = [peer_episodes(kind, i, config, layout) for i in config.options]
    return out
