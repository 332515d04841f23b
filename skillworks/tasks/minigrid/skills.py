"""The learned navigation skill: tabular Q-learning over a relative-goal, egocentric observation.

One skill serves every "go to" option.  Its observation of a target cell ``g`` is

    x(s, g) = (clip(forward, −C, C), clip(right, −C, C), b_front, b_left, b_right)

where ``(forward, right)`` is ``g − agent_pos`` in the agent's frame
(:func:`skillworks.tasks.minigrid.state.relative`) and ``b_*`` say whether the cell ahead, to the
left, to the right cannot be entered (a wall, a closed door, a key, …; never the target itself).
Nothing in ``x`` names a layout, so what is learned in one layout holds in every regenerated one.
Two modes share the observation and keep a table each: **reach** (stand on ``g``: the goal, an
opening, the cell beyond a door) and **face** (stand next to ``g`` facing it: a key, a door).
Actions are MiniGrid's ``left``, ``right``, ``forward``; ``forward`` is masked where ``b_front`` says it
would not move the agent (a no-op the table would otherwise have to unlearn through its own bootstrap).

Learning is :class:`options.learners.QLearning` on the index of ``x`` (its ``update`` on
``Transition.step``) with discount ``gamma`` and reward

    r = 1[subgoal holds in s'] + γ Φ(s') − Φ(s),     Φ(s) = −κ ‖g − agent_pos‖₁

(the transition is terminal where the subgoal holds, and cut — truncated, bootstrapping — where the
env's episode ends first): the subgoal's indicator plus a potential-based
shaping term (Ng, Harada & Russell 1999), which leaves the optimal policy unchanged and gives every
step a signal, ``κ = shaping``.  :func:`train_navigation` collects that experience in the task's own
env: episodes reset with layouts drawn from the env's generator; in each, targets are drawn
uniformly among the cells of the agent's rooms and the objects there (keys, doors, the goal,
openings), and the skill runs ε-greedy until the subgoal holds or ``steps_per_target`` steps pass.
Every frame it spends counts in :attr:`NavigationSkill.frames`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from tqdm import tqdm

from minigrid.core.actions import Actions
from minigrid.core.constants import DIR_TO_VEC
from worlds.validation import declare_fields

from options.core.transition import Transition
from options.learners import QLearning

from . import state

__all__ = ["NavigationConfig", "NavigationSkill", "train_navigation", "MODES"]

MODES = ("reach", "face")
ACTIONS = (int(Actions.left), int(Actions.right), int(Actions.forward))


@declare_fields()
@dataclass
class NavigationConfig:
    """Settings of the navigation skill and of its training.

    Attributes:
        clip: ``C``, the largest ``|forward|``, ``|right|`` told apart.
        alpha: Q-learning step size.
        epsilon: exploration rate while training.
        gamma: discount of the skill's own return.
        frames: env frames of training.
        steps_per_target: most steps spent on one target while training.
        shaping: ``κ`` of the shaping potential (0 for none).
        act_epsilon: the options' execution policy is ε-greedy with this ε (it breaks the rare turning
            loops of a greedy table whose values alias two situations).
    """

    clip: int = 4
    alpha: float = 0.5
    epsilon: float = 0.1
    gamma: float = 0.9
    frames: int = 20_000
    steps_per_target: int = 40
    shaping: float = 0.0
    act_epsilon: float = 0.05

    def __post_init__(self):
        if self.clip < 1:
            raise ValueError(f"clip must be ≥ 1, got {self.clip}")
        if self.frames < 0:
            raise ValueError(f"frames must be ≥ 0, got {self.frames}")
        if self.steps_per_target < 1:
            raise ValueError(f"steps_per_target must be ≥ 1, got {self.steps_per_target}")


class NavigationSkill:
    """The two Q-tables (reach, face) over the relative-goal observation (module docstring)."""

    def __init__(self, config: NavigationConfig, seed: int):
        self.config = config
        side = 2 * config.clip + 1
        self.n_states = side * side * 8
        self.learners = {m: QLearning(self.n_states, len(ACTIONS), alpha=config.alpha, epsilon=config.epsilon,
                                      seed=seed + i) for i, m in enumerate(MODES)}
        self.frames = 0
        self.rng = np.random.default_rng([seed, 3])

    def observe(self, env, target: state.Cell) -> int:
        """The index of ``x(s, g)``: ``((f + C)(2C+1) + (r + C)) · 8 + 4 b_front + 2 b_left + b_right``."""
        c = self.config.clip
        f, r = state.relative(env, target)
        f, r = min(max(f, -c), c), min(max(r, -c), c)
        u = env.unwrapped
        fx, fy = (int(v) for v in DIR_TO_VEC[u.agent_dir])
        x, y = int(u.agent_pos[0]), int(u.agent_pos[1])
        bits = 0
        for vx, vy in ((fx, fy), (fy, -fx), (-fy, fx)):        # ahead, left, right
            p = (x + vx, y + vy)
            bits = 2 * bits + int(p != tuple(target) and not state.is_passable(state.cell(env, p)))
        return ((f + c) * (2 * c + 1) + (r + c)) * 8 + bits

    @staticmethod
    def reached(env, target: state.Cell, mode: str) -> bool:
        """The mode's subgoal: ``agent_pos = g`` (reach) or ``front = g`` (face)."""
        if mode == "reach":
            return tuple(int(v) for v in env.unwrapped.agent_pos) == tuple(target)
        return state.front(env) == tuple(target)

    def act(self, env, target: state.Cell, mode: str, epsilon: float | None = None) -> int:
        """A MiniGrid action toward ``target``: with probability ``epsilon`` (default ``act_epsilon``) a
        uniformly drawn allowed action, else the greedy one (random ties), both from the skill's generator."""
        learner = self._learner(mode)
        s = self.observe(env, target)
        mask = _mask(s)
        eps = self.config.act_epsilon if epsilon is None else epsilon
        if eps > 0 and self.rng.random() < eps:
            allowed = np.flatnonzero(mask)
            return ACTIONS[int(allowed[self.rng.integers(len(allowed))])]
        q = np.where(mask, learner.q_values(s), -np.inf)
        best = np.flatnonzero(q == q.max())
        return ACTIONS[int(best[self.rng.integers(len(best))])]

    def _learner(self, mode: str) -> QLearning:
        if mode not in self.learners:
            raise ValueError(f"mode must be one of {MODES}, got {mode!r}")
        return self.learners[mode]

    def learn_step(self, env, target: state.Cell, mode: str) -> tuple[bool, bool]:
        """One ε-greedy step toward ``target`` with its Q-learning update; ``(subgoal holds, episode over)``."""
        learner = self._learner(mode)
        s = self.observe(env, target)
        phi = self._potential(env, target)
        a = learner.act(s, _mask(s))
        _, _, terminated, truncated, _ = env.step(ACTIONS[a])
        self.frames += 1
        done = self.reached(env, target, mode)
        if not done and not (terminated or truncated):
            s2 = self.observe(env, target)
        else:
            s2 = s
        r = float(done) + self.config.gamma * self._potential(env, target) - phi
        # only the subgoal ends the skill's own task; the env's end cuts it (bootstrapping, as at a time limit)
        learner.update(Transition.step(s, a, r, s2, self.config.gamma, done, not done and (terminated or truncated)),
                       _mask(s2))
        return done, terminated or truncated

    def _potential(self, env, target: state.Cell) -> float:
        """``Φ(s) = −κ ‖g − agent_pos‖₁``."""
        u = env.unwrapped
        return -self.config.shaping * (abs(int(target[0]) - int(u.agent_pos[0]))
                                       + abs(int(target[1]) - int(u.agent_pos[1])))


def _mask(s: int) -> np.ndarray:
    """The actions that may move or turn the agent in skill state ``s``: ``forward`` only if ``b_front = 0``."""
    return np.array([True, True, not (s % 8) & 4])


def _targets(env, openings: bool) -> list[tuple[state.Cell, str]]:
    """Training targets in the agent's rooms: their free cells (reach), keys and doors (face), the goal and
    openings (reach)."""
    rm = state.room_map(env, openings)
    rooms = state.agent_rooms(env, rm)
    pos = tuple(int(v) for v in env.unwrapped.agent_pos)
    out: list[tuple[state.Cell, str]] = []
    w, h = rm.labels.shape
    for x in range(w):
        for y in range(h):
            if rm.labels[x, y] in rooms and (x, y) != pos:
                obj = state.cell(env, (x, y))
                if obj is None or obj.type == "goal":
                    out.append(((x, y), "reach"))
                elif obj.type in ("key", "ball", "box"):
                    out.append(((x, y), "face"))
    out.extend((p, "face") for p, _ in state.objects_of(env, "door") if state.rooms_next_to(rm, p) & rooms)
    out.extend((p, "reach") for p in rm.openings if state.rooms_next_to(rm, p) & rooms and p != pos)
    return out


def train_navigation(env, config: NavigationConfig, seed: int, openings: bool = False,
                     progress: bool = False) -> NavigationSkill:
    """Learn a :class:`NavigationSkill` from ``config.frames`` frames of ``env`` (module docstring).

    ``env`` is reset with ``seed`` once, then without a seed (its generator draws every later layout);
    targets are drawn by a generator seeded with ``seed``.
    """
    skill = NavigationSkill(config, seed)
    rng = np.random.default_rng([seed, 2])
    env.reset(seed=seed)
    bar = tqdm(total=config.frames, desc="navigation skill", disable=not progress, leave=False)
    over = False
    while skill.frames < config.frames:
        if over:
            env.reset()
        over = False
        targets = _targets(env, openings)
        if not targets:
            over = True
            continue
        target, mode = targets[int(rng.integers(len(targets)))]
        before = skill.frames
        for _ in range(config.steps_per_target):
            done, over = skill.learn_step(env, target, mode)
            if done or over or skill.frames >= config.frames:
                break
        bar.update(skill.frames - before)
    bar.close()
    return skill
